"""One robot as the dashboard knows it: latest pose, sonar and status, sampled trail and plots,
the behaviour rows and the map, all bounded.

``RobotState`` is owned by ``brooks.viewer.state.StackState`` and changed only under its lock; the
methods here fold one message each and count what they refuse in the ``counts`` they are given.
Fast lock-step runs are sampled, not replayed: the trail and the plots take a sample at most
every ``SAMPLE_DT`` s of sim time.
"""

from __future__ import annotations

import collections
import math
from dataclasses import dataclass, field, replace

import numpy as np

from brooks.messages import (
    ArbiterStatus,
    MapPoints,
    MapSnapshot,
    Pose,
    RobotInfo,
    Sonar,
    Truth,
)

SAMPLE_DT = 0.2
"""s of sim time between trail and plot samples (5 samples per sim second)."""
PLOT_WINDOW = 60.0
"""s of sim time the live plots cover."""
TRAIL_LEN = 600
"""Trail samples kept per robot (two minutes of sim time at SAMPLE_DT)."""
PLOT_REPORTS = (("follow", "error_m"), ("avoid", "nearest_m"))
"""(behaviour, reported number) of the two plotted series: follow's own error (m, + too far)
and avoid's nearest obstacle (m from the body), as their desires reported them."""
REPORT_AGE = 0.5
"""s of sim time: a status further behind the sampled Truth than this gives the reported series
a gap (the arbiter is silent or the stack is stalled), not its old values."""
MAX_BEHAVIOURS = 32
"""Behaviour rows kept per robot (the arbiter's own limit); the highest priorities win."""
MAX_PENDING = 64
"""Map batches held while a snapshot is awaited; older ones go (the snapshot covers them)."""
REMOVED_S = 5.0
"""s (wall) a behaviour that no longer exists stays in the table, greyed as "removed", before
it leaves (``RobotState.review``)."""
TRAIL_S = 60.0
"""s of sim time of the true path drawn behind the robot (the newest TRAIL_S / SAMPLE_DT
samples), fading with age, so a moving robot shows it moves."""
TRAIL_NEW = (170, 80, 0)
"""Colour of the newest trail segment (dark orange, apart from the robot's orange ring)."""
TRAIL_OLD = (255, 228, 200)
"""Colour the trail fades to at TRAIL_S old (near the page's white)."""


def fading_trail(trail, seconds: float = TRAIL_S) -> tuple[np.ndarray, np.ndarray]:
    """The last ``seconds`` of ``trail`` (x, y samples SAMPLE_DT apart) as viser segments
    (N, 2, 3) float32 m at z = 0 and colours (N, 2, 3) uint8 from TRAIL_OLD (oldest) to
    TRAIL_NEW (newest); empty arrays with fewer than two samples."""
    keep = max(2, int(round(seconds / SAMPLE_DT)) + 1)
    pts = np.asarray(list(trail)[-keep:], dtype=np.float32).reshape(-1, 2)
    if len(pts) < 2:
        return np.zeros((0, 2, 3), np.float32), np.zeros((0, 2, 3), np.uint8)
    xyz = np.concatenate([pts, np.zeros((len(pts), 1), np.float32)], axis=1)
    seg = np.stack([xyz[:-1], xyz[1:]], axis=1)
    # age 1 (oldest kept, or TRAIL_S) .. 0 (newest), per segment end
    ages = (len(pts) - 1 - np.arange(len(pts), dtype=np.float64)) * SAMPLE_DT / seconds
    f = np.clip(ages, 0.0, 1.0)[:, None]
    rgb = np.asarray(TRAIL_NEW) * (1 - f) + np.asarray(TRAIL_OLD) * f
    rgb = np.round(rgb).astype(np.uint8)
    return seg, np.stack([rgb[:-1], rgb[1:]], axis=1)


def own_services(robot: str, services, robots) -> dict[str, str] | None:
    """Behaviour name -> supervisor state of ``robot``'s behaviour services (``name`` for r0,
    ``name.rN`` for robot rN, the supervisor's naming); None when no supervisor's table is known.
    ``robots``: the robot names, so r0 does not claim another robot's ``name.rN``."""
    if services is None:
        return None
    out: dict[str, str] = {}
    for s in services:
        if s.kind != "behaviour":
            continue
        base, _, suffix = s.name.rpartition(".")
        if robot != "r0" and base and suffix == robot:
            out[base] = s.state
        elif robot == "r0" and not (base and suffix in robots):
            out[s.name] = s.state
    return out


def reported(status: ArbiterStatus | None, behaviour: str, name: str) -> float:
    """The number ``name`` that ``behaviour`` reported with its desire for ``status``'s tick
    (``Desire.report``, carried in the arbiter's row for it); NaN when there is no status, no
    row, or the row has no such number (not running, late, or not reporting it)."""
    if status is None:
        return math.nan
    for b in status.behaviours:
        if b.name == behaviour:
            for m in b.report:
                if m.name == name:
                    return m.value
            return math.nan
    return math.nan


def _pending() -> collections.deque:
    return collections.deque(maxlen=MAX_PENDING)


@dataclass
class RobotState:
    """Everything the dashboard knows about one robot."""

    robot: str
    info: RobotInfo | None = None
    truth: Truth | None = None
    pose: Pose | None = None
    sonar: Sonar | None = None
    status: ArbiterStatus | None = None
    trail: collections.deque = field(default_factory=lambda: collections.deque(maxlen=TRAIL_LEN))
    plot: collections.deque = field(default_factory=collections.deque)  # see PLOT_REPORTS:
    # (t s, follow's error_m, avoid's nearest_m, true clearance m), NaN where none
    points: list[float] = field(default_factory=list)  # flat x, y, m: the whole map so far
    lines: list[float] = field(default_factory=list)
    map_seq: int = -1  # last batch applied
    pending: collections.deque = field(default_factory=_pending)  # batches awaiting a snapshot
    map_epoch: int = 0  # bumped when the map restarts (reset), so the scene drops its chunks
    needs_snapshot: bool = True
    behaviours: dict[str, dict] = field(default_factory=dict)  # name -> last BehaviourStatus row
    last_sample_t: float = -math.inf
    n_points: int = 0  # coordinates in ``points`` at snapshot time (points is append-only)
    status_at: float = -math.inf  # monotonic s when ``status`` arrived (its age in the panel)
    truth_at: float = -math.inf  # monotonic s when ``truth`` arrived

    def copy(self) -> RobotState:
        """A copy for one render (``points`` is shared: it is only ever appended to)."""
        return replace(
            self,
            trail=collections.deque(self.trail),
            plot=collections.deque(self.plot),
            lines=list(self.lines),
            pending=collections.deque(),
            behaviours={k: dict(v) for k, v in self.behaviours.items()},
            n_points=len(self.points),
        )

    def new_run(self) -> None:
        """A reset or a simulator restart: forget the old run's pose, sonar, winner, command,
        behaviour rows, trail and plots. The map stays: it is the mapper's to keep or restart
        (it keeps it and goes on numbering batches; a batch numbered 0 starts the map over)."""
        self.truth = self.pose = self.sonar = self.status = None
        self.status_at = self.truth_at = -math.inf
        self.behaviours = {}
        self.trail.clear()
        self.plot.clear()
        self.last_sample_t = -math.inf

    def clear_map(self) -> None:
        """Forget the map (the mapper started over) and ask for a snapshot."""
        self.points = []
        self.lines = []
        self.map_seq = -1
        self.map_epoch += 1
        self.pending.clear()
        self.needs_snapshot = True

    def review(self, services: dict[str, str] | None, now: float) -> None:
        """Mark each behaviour row that no longer exists "removed" (at ``now``, monotonic s) and
        drop it ``REMOVED_S`` later. A row exists while it is alive, or (``services``: this
        robot's ``own_services``) while the supervisor lists its service, or (no supervisor
        known) while the arbiter lists it. Each row's ``service`` is its supervisor state."""
        for name, row in list(self.behaviours.items()):
            svc = None if services is None else services.get(name)
            row["service"] = svc
            listed = row.get("listed", True)
            exists = row["alive"] or (listed if services is None else svc is not None)
            if exists:
                row["removed"] = None
            elif row.get("removed") is None:
                row["removed"] = now
            gone = row["removed"] is not None and now - row["removed"] > REMOVED_S
            if gone and not listed:  # a listed one stays hidden, or it would come back
                del self.behaviours[name]

    def apply(self, msg, counts) -> None:
        """Fold a Truth, Sonar, Pose or ArbiterStatus of the current run; the newest wins."""
        if isinstance(msg, Truth):
            self._truth(msg)
        elif isinstance(msg, Sonar):
            if self.sonar is None or msg.tick >= self.sonar.tick:
                self.sonar = msg
        elif isinstance(msg, Pose):
            if self.pose is None or msg.tick >= self.pose.tick:
                self.pose = msg
        elif self.status is None or msg.tick >= self.status.tick:
            self._status(msg, counts)

    def _truth(self, msg: Truth) -> None:
        if self.truth is not None and msg.tick < self.truth.tick:
            return  # late: a newer one is shown
        self.truth = msg
        if msg.t - self.last_sample_t < SAMPLE_DT - 1e-6:  # tolerate float tick * dt
            return
        self.last_sample_t = msg.t
        self.trail.append((msg.x, msg.y))
        status = self.status
        if status is not None and msg.t - status.t > REPORT_AGE:
            status = None  # the arbiter fell silent: a gap, not its old numbers
        err, near = (reported(status, b, name) for b, name in PLOT_REPORTS)
        self.plot.append((msg.t, err, near, msg.clearance))
        while self.plot and self.plot[0][0] < msg.t - PLOT_WINDOW:
            self.plot.popleft()

    def _status(self, msg: ArbiterStatus, counts) -> None:
        self.status = msg
        rows = sorted(msg.behaviours, key=lambda b: (-b.priority, b.name))[:MAX_BEHAVIOURS]
        if len(msg.behaviours) > MAX_BEHAVIOURS:
            counts["behaviours_dropped"] += len(msg.behaviours) - MAX_BEHAVIOURS
        listed = {b.name for b in rows}
        for name, row in self.behaviours.items():
            if name not in listed:  # the arbiter no longer lists it: gone
                row.update(
                    alive=False, answered=False, active=False, suppressed=False, listed=False
                )
        for b in rows:
            if b.name not in self.behaviours and len(self.behaviours) >= MAX_BEHAVIOURS:
                # full: forget a row the arbiter no longer lists (there is one, since at most
                # MAX_BEHAVIOURS names are listed and this one is not kept yet)
                del self.behaviours[next(n for n in self.behaviours if n not in listed)]
            old = self.behaviours.get(b.name, {})
            self.behaviours[b.name] = {
                "listed": True,
                "removed": old.get("removed"),
                "service": old.get("service"),
                "priority": b.priority,
                "state": b.state,
                "alive": b.alive,
                "answered": b.answered,
                "active": b.active,
                "suppressed": b.suppressed,
                "required": b.required,
            }

    def add_points(self, msg: MapPoints, free: int, counts) -> None:
        """One batch: in order it is drawn; a gap or a late join asks for a snapshot. At most
        ``free`` more coordinates are kept (the all-robots budget)."""
        if msg.seq == 0 and self.map_seq >= 0:
            self.clear_map()  # the mapper started over
            self.needs_snapshot = False
        if self.needs_snapshot and msg.seq > 0:
            self.pending.append(msg)  # joined late: hold batches until the snapshot arrives
            return
        if msg.seq <= self.map_seq:
            return  # already have it
        if msg.seq != self.map_seq + 1:
            counts["map_gap"] += 1
            self.needs_snapshot = True  # missed a batch: catch up from the mapper
            self.pending.append(msg)
            return
        self.needs_snapshot = False
        self._extend(msg.xy, free, counts)
        self.map_seq = msg.seq

    def _extend(self, xy: list[float], free: int, counts) -> int:
        if len(xy) <= free:
            self.points.extend(xy)
            return free - len(xy)
        counts["map_full"] += 1
        return free

    def set_snapshot(self, msg: MapSnapshot, free: int, counts) -> None:
        """The mapper's whole map, then the held batches that follow it; ``free`` coordinates
        may be added to what this robot holds now."""
        pending = sorted(self.pending, key=lambda b: b.seq)
        self.pending.clear()
        if msg.seq >= self.map_seq:
            free += len(self.points)
            if len(msg.xy) > free:
                counts["map_full"] += 1
            self.points = list(msg.xy[: free - free % 2])
            free -= len(self.points)
            self.lines = list(msg.lines)
            self.map_seq = msg.seq
            self.map_epoch += 1  # the scene redraws the map from scratch
        self.needs_snapshot = False
        for batch in pending:
            if batch.seq == self.map_seq + 1:
                free = self._extend(batch.xy, free, counts)
                self.map_seq = batch.seq
