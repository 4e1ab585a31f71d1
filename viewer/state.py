"""The dashboard's Zenoh side: subscribe to the stack and keep the latest data per robot.

Zenoh callbacks only queue decoded messages (``brooks.bus.Inbox``); one worker thread applies
them to a ``StackState`` under a lock, and the render loop reads copies with ``snapshot()``.
Fast lock-step runs are sampled, not replayed: only the newest pose, sonar and status are
kept, the trail and the plots take a sample at most every ``SAMPLE_DT`` s of sim time.
"""

from __future__ import annotations

import collections
import logging
import math
import threading
from dataclasses import dataclass, field

import zenoh

from brooks import bus
from brooks.keys import Keys
from brooks.messages import (
    ArbiterStatus,
    Clock,
    MapLines,
    MapPoints,
    MapSnapshot,
    Pose,
    RobotInfo,
    Sonar,
    Truth,
    WorldInfo,
)

log = logging.getLogger("brooks.viewer")

SAMPLE_DT = 0.2
"""s of sim time between trail and plot samples (5 samples per sim second)."""
PLOT_WINDOW = 60.0
"""s of sim time the live plots cover."""
TRAIL_LEN = 600
"""Trail samples kept per robot (two minutes of sim time at SAMPLE_DT)."""
FOLLOW_SETPOINT = 0.5
"""m, the seed's edge-following distance; the plotted follow error is side range - this."""
FOLLOW_RANGE = 1.0
"""m, edges farther than this are not followed (the seed's 1000 mm)."""
SIDE_MIN, SIDE_MAX = math.radians(30.0), math.radians(130.0)
"""|heading| band (rad) of the side-looking transducers used for the follow error."""


def follow_error(sonar: Sonar, info: RobotInfo | None) -> float:
    """Nearest side-looking sonar range minus FOLLOW_SETPOINT, m; NaN when no edge is in range.

    Without RobotInfo every transducer counts. This is the dashboard's own estimate of what the
    follow behaviour is correcting, so it shows even while another behaviour wins.
    """
    ranges = sonar.ranges
    if info is not None and len(info.sonar_heading) == len(ranges):
        side = [SIDE_MIN <= abs(h) <= SIDE_MAX for h in info.sonar_heading]
        ranges = [r for r, s in zip(ranges, side, strict=True) if s]
    near = min(ranges, default=math.inf)
    return near - FOLLOW_SETPOINT if near <= FOLLOW_RANGE else math.nan


@dataclass
class RobotState:
    """Everything the dashboard knows about one robot; owned by StackState's lock."""

    robot: str
    info: RobotInfo | None = None
    truth: Truth | None = None
    pose: Pose | None = None
    sonar: Sonar | None = None
    status: ArbiterStatus | None = None
    trail: collections.deque = field(default_factory=lambda: collections.deque(maxlen=TRAIL_LEN))
    plot: collections.deque = field(default_factory=collections.deque)  # (t, err, sonar, clear)
    points: list[float] = field(default_factory=list)  # flat x, y, m: the whole map so far
    lines: list[float] = field(default_factory=list)
    map_seq: int = -1  # last batch applied
    pending: list = field(default_factory=list)  # MapPoints held until a snapshot arrives
    map_epoch: int = 0  # bumped when the map restarts (reset), so the scene drops its chunks
    needs_snapshot: bool = True
    behaviours: dict[str, dict] = field(default_factory=dict)  # name -> last BehaviourStatus row
    last_sample_t: float = -math.inf
    n_points: int = 0  # coordinates in ``points`` at snapshot time (points is append-only)


@dataclass
class Snapshot:
    """A copy of StackState for one render: safe to read without the lock."""

    world: WorldInfo | None
    clock: Clock | None
    robots: dict[str, RobotState]
    version: int


class StackState:
    """Latest data per robot, thread safe. ``apply(key, msg)`` is the only writer."""

    def __init__(self):
        self.lock = threading.Lock()
        self.world: WorldInfo | None = None
        self.clock: Clock | None = None
        self.robots: dict[str, RobotState] = {}
        self.version = 0
        self.counts: collections.Counter = collections.Counter()

    def robot(self, name: str) -> RobotState:
        """The state of robot ``name``, created on first mention (call with the lock held)."""
        r = self.robots.get(name)
        if r is None:
            r = self.robots[name] = RobotState(name)
        return r

    def apply(self, key: str, msg) -> None:
        """Fold one message into the state."""
        with self.lock:
            self.version += 1
            self.counts[type(msg).__name__] += 1
            if isinstance(msg, Clock):
                if self.clock is not None and msg.tick < self.clock.tick:
                    self._restart()
                self.clock = msg
            elif isinstance(msg, WorldInfo):
                self.world = msg
                for name in msg.robots:
                    self.robot(name)
            elif isinstance(msg, Truth):
                self._truth(msg)
            elif isinstance(msg, Sonar):
                self.robot(msg.robot).sonar = msg
            elif isinstance(msg, Pose):
                self.robot(msg.robot).pose = msg
            elif isinstance(msg, ArbiterStatus):
                self._status(msg)
            elif isinstance(msg, RobotInfo):
                self.robot(msg.robot).info = msg
            elif isinstance(msg, MapPoints):
                self._points(msg)
            elif isinstance(msg, MapLines):
                self.robot(msg.robot).lines = list(msg.lines)
            elif isinstance(msg, MapSnapshot):
                self._snapshot(msg)

    def _restart(self) -> None:
        """The sim went back in time (reset): forget trails, plots and maps."""
        for r in self.robots.values():
            r.trail.clear()
            r.plot.clear()
            r.last_sample_t = -math.inf
            self._clear_map(r)

    @staticmethod
    def _clear_map(r: RobotState) -> None:
        r.points = []
        r.lines = []
        r.map_seq = -1
        r.map_epoch += 1
        r.pending = []
        r.needs_snapshot = True

    def _truth(self, msg: Truth) -> None:
        r = self.robot(msg.robot)
        r.truth = msg
        if msg.t < r.last_sample_t:
            r.last_sample_t = -math.inf
        if msg.t - r.last_sample_t < SAMPLE_DT - 1e-6:  # tolerate float tick * dt
            return
        r.last_sample_t = msg.t
        r.trail.append((msg.x, msg.y))
        sonar_min = min(r.sonar.ranges) if r.sonar is not None else math.nan
        err = follow_error(r.sonar, r.info) if r.sonar is not None else math.nan
        r.plot.append((msg.t, err, sonar_min, msg.clearance))
        while r.plot and r.plot[0][0] < msg.t - PLOT_WINDOW:
            r.plot.popleft()

    def _status(self, msg: ArbiterStatus) -> None:
        r = self.robot(msg.robot)
        r.status = msg
        seen = set()
        for b in msg.behaviours:
            seen.add(b.name)
            r.behaviours[b.name] = {
                "priority": b.priority,
                "state": b.state,
                "alive": b.alive,
                "answered": b.answered,
                "active": b.active,
                "suppressed": b.suppressed,
            }
        for name, row in r.behaviours.items():
            if name not in seen:  # the arbiter no longer lists it: gone
                row.update(alive=False, answered=False, active=False, suppressed=False)

    def _points(self, msg: MapPoints) -> None:
        r = self.robot(msg.robot)
        if msg.seq == 0 and r.map_seq >= 0:
            self._clear_map(r)  # the mapper started over
            r.needs_snapshot = False
        if r.needs_snapshot and msg.seq > 0:
            r.pending.append(msg)  # joined late: hold batches until the snapshot arrives
            return
        if msg.seq <= r.map_seq:
            return  # already have it
        if msg.seq != r.map_seq + 1:
            self.counts["map_gap"] += 1
            r.needs_snapshot = True  # missed a batch: catch up from the mapper
            r.pending.append(msg)
            return
        r.needs_snapshot = False
        r.points.extend(msg.xy)
        r.map_seq = msg.seq

    def _snapshot(self, msg: MapSnapshot) -> None:
        r = self.robot(msg.robot)
        pending, r.pending = r.pending, []
        if msg.seq >= r.map_seq:
            r.points = list(msg.xy)
            r.lines = list(msg.lines)
            r.map_seq = msg.seq
            r.map_epoch += 1  # the scene redraws the map from scratch
        r.needs_snapshot = False
        for batch in sorted(pending, key=lambda b: b.seq):
            if batch.seq == r.map_seq + 1:
                r.points.extend(batch.xy)
                r.map_seq = batch.seq

    def snapshot(self) -> Snapshot:
        """A copy for the render loop (points lists are shared but only ever appended to)."""
        with self.lock:
            robots = {}
            for name, r in self.robots.items():
                c = RobotState(
                    name,
                    r.info,
                    r.truth,
                    r.pose,
                    r.sonar,
                    r.status,
                    collections.deque(r.trail),
                    collections.deque(r.plot),
                    r.points,
                    list(r.lines),
                    r.map_seq,
                    [],
                    r.map_epoch,
                    r.needs_snapshot,
                    {k: dict(v) for k, v in r.behaviours.items()},
                    r.last_sample_t,
                    len(r.points),
                )
                robots[name] = c
            return Snapshot(self.world, self.clock, robots, self.version)


class Feed:
    """Subscribes to the stack, feeds a StackState, and fetches world, robot info and snapshots.

    Requests run on the worker thread (never in a Zenoh callback) with short timeouts, and are
    retried every ``retry`` s until answered, so the dashboard can join a stack at any time.
    """

    TOPICS = (
        "clock",
        "*/truth",
        "*/sonar",
        "*/map/pose",
        "*/map/points",
        "*/map/lines",
        "*/arbiter/status",
    )

    def __init__(
        self,
        session: zenoh.Session,
        keys: Keys,
        state: StackState,
        retry: float = 1.0,
        query_timeout: float = 0.5,
    ):
        self.session, self.keys, self.state = session, keys, state
        self.retry, self.query_timeout = retry, query_timeout
        self.inbox = bus.Inbox(name="viewer")
        self.subs = [session.declare_subscriber(f"{keys.ns}/{t}", self.inbox) for t in self.TOPICS]
        self._next_poll = 0.0

    def run(self, stop: threading.Event) -> None:
        """Apply queued messages until ``stop``; poll the queryables now and then."""
        import time

        while not stop.is_set():
            first = self.inbox.get(timeout=0.05)
            for key, msg in ([first] if first else []) + self.inbox.drain():
                self.state.apply(key, msg)
            now = time.monotonic()
            if now >= self._next_poll:
                self._next_poll = now + self.retry
                self.poll()

    def poll(self) -> None:
        """Ask for what is still missing: the world, each robot's info, map snapshots."""
        st = self.state
        with st.lock:
            need_world = st.world is None
            need_info = [n for n, r in st.robots.items() if r.info is None]
            need_snap = [n for n, r in st.robots.items() if r.needs_snapshot]
        if need_world:
            self._ask(self.keys.world(), WorldInfo)
        for name in need_info:
            self._ask(self.keys.robot_info(name), RobotInfo)
        for name in need_snap:
            self._ask(self.keys.map_snapshot(name), MapSnapshot)

    def _ask(self, key: str, expected: type) -> None:
        try:
            for reply in self.session.get(key, timeout=self.query_timeout):
                if reply.ok is None:
                    continue
                try:
                    msg = bus.decode(reply.ok.payload.to_bytes(), expected)
                except bus.DecodeError as exc:
                    self.state.counts["bad_reply"] += 1
                    log.warning("bad reply on %s: %s", key, exc)
                    continue
                self.state.apply(key, msg)
        except zenoh.ZError as exc:  # session closing
            log.debug("query %s failed: %s", key, exc)

    def close(self) -> None:
        for s in self.subs:
            s.undeclare()
