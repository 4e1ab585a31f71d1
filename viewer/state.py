"""What the dashboard knows about the stack: the latest data per robot, kept bounded.

``StackState.apply(key, msg)`` is the only writer (the feed's worker thread and its asker
thread, under one lock); the render loop reads copies with ``snapshot()``. Fast lock-step runs
are sampled, not replayed: only the newest pose, sonar and status are kept, the trail and the
plots take a sample at most every ``SAMPLE_DT`` s of sim time. The plots' behaviour series are
what the behaviours reported (``PLOT_REPORTS``: follow's ``error_m``, avoid's ``nearest_m``,
carried in the arbiter's status rows), a gap (NaN) where they did not.

Runs: every tick-ordered message is judged by a ``brooks.ticks.TickGate`` (one per robot for
Truth, Sonar, ArbiterStatus and Pose, one for Clock). The simulator's own streams (Truth, Sonar)
lead: they pass ``admit`` and may start a run. The arbiter's status and the mapper's pose follow:
they count only with the epoch the robot's gate holds and a tick at most ``AHEAD`` past its
newest, so a service that does not copy the epoch (or a forger) cannot flip the run back and
forth. A new epoch (a reset or a simulator restart) drops the robot's run state (pose, sonar,
trail, plots, winner, command, behaviour rows), on the Clock's new epoch already (the Clock moves
every robot's gate to it) or on the robot's own Truth or Sonar, whichever comes first; the
Clock's gate records the reset for the panel. Messages of another run or implausibly far ahead
are counted and ignored. Map messages must carry the robot's current epoch; the map itself
outlives a reset as the mapper's does (a batch numbered 0 starts it over).

Bounds: robots are the ones ``WorldInfo`` lists (at most ``MAX_UNLISTED`` before it is known),
at most ``MAX_BEHAVIOURS`` behaviour rows per robot, ``MAX_PENDING`` held map batches,
``MAX_MAP_POINTS`` map points in all, ``MAX_HOSTS`` supervisors' tables and ``MAX_SERVICES``
supervisor rows in all. Nothing is keyed by a name from the wire without one of these limits.

Supervisors: each host's supervisor puts its table on ``<ns>/services/<host>`` every second;
the panel shows the rows of every host's newest table, and ``expire_services`` drops a host's
table once it is older than the given age (that supervisor is gone or cut off). Behaviour rows
whose service no longer exists are marked removed and leave ``REMOVED_S`` later
(``RobotState.review``, run on every status and every table).
"""

from __future__ import annotations

import collections
import threading
import time
from dataclasses import dataclass, field

from brooks.viewer.robot import (  # noqa: F401 (the names the dashboard's users import from here)
    MAX_BEHAVIOURS,
    MAX_PENDING,
    PLOT_REPORTS,
    PLOT_WINDOW,
    REMOVED_S,
    REPORT_AGE,
    SAMPLE_DT,
    TRAIL_LEN,
    RobotState,
    own_services,
    reported,
)

from brooks.keys import check_chunk
from brooks.logs import clip
from brooks.messages import (
    ArbiterStatus,
    Clock,
    MapLines,
    MapPoints,
    MapSnapshot,
    Pose,
    RobotInfo,
    ServiceInfo,
    Sonar,
    SupervisorReply,
    Truth,
    WorldInfo,
)
from brooks.ticks import AHEAD_, NEW, OK, OLD, TickGate

MAX_ROBOTS = 256
"""Robots taken from a WorldInfo (the simulator is measured up to 100)."""
MAX_UNLISTED = 16
"""Robots accepted from messages before the WorldInfo says which exist."""
MAX_MAP_POINTS = 1_000_000
"""Map points kept over all robots (the codec's longest list); further batches are dropped."""
MAX_SERVICES = 64
"""Supervisor rows kept, over all hosts' tables."""
MAX_HOSTS = 16
"""Supervisors' tables kept; a table from one more host is counted (``too_many_hosts``) and
dropped."""
NAME_LEN = 64
"""Characters kept of a name from the wire (robot ids, supervisor rows)."""


def _valid_robot(name: str) -> bool:
    try:
        check_chunk(name, "robot")
    except ValueError:
        return False
    return len(name) <= NAME_LEN


@dataclass
class Reset:
    """A new run seen on the Clock: when (wall, s since the epoch), its epoch and first tick."""

    wall: float
    epoch: int
    tick: int


@dataclass
class Service:
    """One supervisor row, clipped for display."""

    name: str
    kind: str
    impl: str
    state: str
    restarts: int
    host: str = ""  # the supervisor (its key's last chunk) whose table lists it


@dataclass
class Snapshot:
    """A copy of StackState for one render: safe to read without the lock."""

    world: WorldInfo | None
    clock: Clock | None
    robots: dict[str, RobotState]
    version: int
    resets: int = 0  # new runs seen after the first
    last_reset: Reset | None = None
    services: list[Service] | None = None  # None: no supervisor answered (yet)
    ignored: dict[str, int] = field(default_factory=dict)  # "old run" / "far ahead" -> count
    now: float | None = None  # the state's monotonic clock at the copy (ages: status_at ...)


class StackState:
    """Latest data per robot, thread safe. ``apply(key, msg)`` is the only writer.

    ``clock`` (monotonic s) drives the tick gates' quiet rule and ``wall`` (s since 1970) stamps
    resets; both are injectable so tests do not depend on timing.
    """

    def __init__(self, clock=None, wall=None):
        self.lock = threading.Lock()
        self._mono = clock or time.monotonic
        self._wall = wall or time.time
        self.world: WorldInfo | None = None
        self.world_stale = False  # a new run began: ask for the world again
        self.listed: set[str] | None = None  # robots the world lists; None until it is known
        self.clock: Clock | None = None
        self.clock_gate = TickGate(clock=self._mono)
        self.robots: dict[str, RobotState] = {}
        self.gates: dict[str, TickGate] = {}
        self.resets = 0
        self.last_reset: Reset | None = None
        self.services: list[Service] | None = None  # every host's rows; None: no table
        self.tables: dict[str, tuple[float, list[Service]]] = {}  # host -> (when, its rows)
        self.version = 0
        self.counts: collections.Counter = collections.Counter()  # keys are ours, never the wire's

    def robot(self, name: str) -> RobotState | None:
        """The state of robot ``name``, created on first mention; None for a robot the world
        does not list (or one too many before the world is known). Call with the lock held."""
        r = self.robots.get(name)
        if r is not None:
            return r
        if self.listed is not None:
            if name not in self.listed:
                self.counts["unknown_robot"] += 1
                return None
        elif len(self.robots) >= MAX_UNLISTED or not _valid_robot(name):
            self.counts["unknown_robot"] += 1
            return None
        r = self.robots[name] = RobotState(name)
        self.gates[name] = TickGate(clock=self._mono)
        return r

    def apply(self, key: str, msg) -> None:
        """Fold one message into the state."""
        with self.lock:
            self.version += 1
            self.counts[type(msg).__name__] += 1
            if isinstance(msg, Clock):
                self._clock(msg)
            elif isinstance(msg, WorldInfo):
                self._world(msg)
            elif isinstance(msg, SupervisorReply):
                self._services(key, msg)
            elif isinstance(msg, Truth | Sonar | Pose | ArbiterStatus):
                self._run_message(msg)
            elif isinstance(msg, RobotInfo):
                r = self.robot(msg.robot)
                if r is not None:
                    r.info = msg
            elif isinstance(msg, MapPoints | MapLines | MapSnapshot):
                self._map_message(msg)

    def no_supervisor(self) -> None:
        """No supervisor is heard any more: every host's rows are forgotten."""
        with self.lock:
            if self.services is not None:
                self.version += 1
            self.tables.clear()
            self.services = None
            self._review_all()

    def expire_services(self, max_age: float) -> None:
        """Drop each host's table older than ``max_age`` s (its supervisor stopped putting)."""
        with self.lock:
            now = self._mono()
            old = [h for h, (when, _rows) in self.tables.items() if now - when > max_age]
            for host in old:
                del self.tables[host]
            if old:
                self.version += 1
                self.counts["stale_table"] += len(old)
                self._merge_tables()

    # -- runs ------------------------------------------------------------------------------

    def _judge(self, gate: TickGate, msg) -> str:
        verdict = gate.admit(msg.epoch, msg.tick)
        if verdict == OLD:
            self.counts["old_run"] += 1
        elif verdict == AHEAD_:
            self.counts["far_ahead"] += 1
        return verdict

    def _clock(self, msg: Clock) -> None:
        verdict = self._judge(self.clock_gate, msg)
        if verdict == NEW:
            if self.clock_gate.epochs > 1:
                self.resets += 1
                self.last_reset = Reset(self._wall(), msg.epoch, msg.tick)
                self.world_stale = True  # a restarted simulator may serve another world
                self._new_run_everywhere(msg)
            self.clock = msg
        elif verdict != OLD and verdict != AHEAD_:
            if self.clock is None or msg.tick >= self.clock.tick:
                self.clock = msg

    def _new_run_everywhere(self, msg: Clock) -> None:
        """The Clock began a new run: each robot's gate is moved to it and its old run's
        winner, command and rows dropped now, not at its first Truth of the new run."""
        for name, r in self.robots.items():
            gate = self.gates[name]
            if gate.epoch != msg.epoch and gate.admit(msg.epoch, msg.tick) == NEW:
                r.new_run()

    def _run_message(self, msg) -> None:
        r = self.robot(msg.robot)
        if r is None:
            return
        gate = self.gates[msg.robot]
        if isinstance(msg, Truth | Sonar):
            verdict = self._judge(gate, msg)
        else:
            verdict = self._follow(gate, msg)
        if verdict == OLD or verdict == AHEAD_:
            return
        if verdict == NEW:
            r.new_run()
        before = r.status, r.truth
        r.apply(msg, self.counts)
        if r.truth is not before[1]:
            r.truth_at = self._mono()
        if r.status is not before[0]:
            r.status_at = self._mono()
            r.review(own_services(r.robot, self.services, self.robots), r.status_at)

    def _review_all(self) -> None:
        """Every robot's behaviour rows against the supervisors' tables as they are now."""
        now = self._mono()
        for r in self.robots.values():
            r.review(own_services(r.robot, self.services, self.robots), now)

    def _follow(self, gate: TickGate, msg) -> str:
        """OK for a status or pose of the gate's run and not far past its newest tick."""
        if msg.epoch != gate.epoch:
            self.counts["old_run" if gate.epoch is not None else "before_run"] += 1
            return OLD
        if msg.tick > gate.tick + gate.ahead:
            self.counts["far_ahead"] += 1
            return AHEAD_
        return OK

    def _world(self, msg: WorldInfo) -> None:
        self.world = msg
        self.world_stale = False
        names = [n for n in msg.robots[:MAX_ROBOTS] if _valid_robot(n)]
        self.listed = set(names)
        for name in [n for n in self.robots if n not in self.listed]:
            del self.robots[name], self.gates[name]  # the world says it does not exist
        for name in names:
            self.robot(name)

    # -- the map ---------------------------------------------------------------------------

    def _map_message(self, msg) -> None:
        r = self.robot(msg.robot)
        if r is None:
            return
        run = self.gates[msg.robot].epoch
        if run is not None and msg.epoch != run:
            self.counts["map_other_run"] += 1
            return
        if isinstance(msg, MapPoints):
            r.add_points(msg, self._free(), self.counts)
        elif isinstance(msg, MapLines):
            r.lines = list(msg.lines)
        else:
            r.set_snapshot(msg, self._free(), self.counts)

    def _free(self) -> int:
        """Map coordinates still allowed under MAX_MAP_POINTS (over all robots)."""
        return 2 * MAX_MAP_POINTS - sum(len(x.points) for x in self.robots.values())

    # -- the supervisor --------------------------------------------------------------------

    def _services(self, key: str, msg: SupervisorReply) -> None:
        """One host's table (the host is the key's last chunk), kept beside the others'."""
        if not msg.ok:
            return
        host = clip(key.rpartition("/")[2], NAME_LEN)
        if host not in self.tables and len(self.tables) >= MAX_HOSTS:
            self.counts["too_many_hosts"] += 1
            return
        rows: list[ServiceInfo] = list(msg.services or [])[:MAX_SERVICES]
        self.tables[host] = (
            self._mono(),
            [
                Service(
                    clip(s.name, NAME_LEN),
                    clip(s.kind, NAME_LEN),
                    clip(s.impl, NAME_LEN),
                    clip(s.state, NAME_LEN),
                    s.restarts,
                    host,
                )
                for s in rows
            ],
        )
        self._merge_tables()

    def _merge_tables(self) -> None:
        """``services``: every host's rows, hosts in name order, at most MAX_SERVICES."""
        if not self.tables:
            self.services = None
            self._review_all()
            return
        merged = [row for host in sorted(self.tables) for row in self.tables[host][1]]
        self.services = merged[:MAX_SERVICES]
        self._review_all()

    def snapshot(self) -> Snapshot:
        """A copy for the render loop."""
        with self.lock:
            return Snapshot(
                self.world,
                self.clock,
                {name: r.copy() for name, r in self.robots.items()},
                self.version,
                self.resets,
                self.last_reset,
                list(self.services) if self.services is not None else None,
                {
                    "old run": self.counts["old_run"],
                    "far ahead": self.counts["far_ahead"],
                    "unknown robot": self.counts["unknown_robot"],
                },
                self._mono(),
            )
