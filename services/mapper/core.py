"""The mapper's logic without transport: odometry and sonar in, pose, point batches and lines out.

What it believes (docs/mapper.md, "What the mapper refuses"):
- Run epochs: one ``TickGate`` judges odometry and sonar together (both come from the same
  simulator step with the same epoch and tick). ``NEW`` (a reset or a simulator restart) ends
  the run: dead reckoning restarts at the start pose with the new run's first odometry (the map,
  in the world frame, is kept); ``OLD`` and ``AHEAD`` messages are refused. An odometry tick at
  or below the newest of its run is a duplicate or stale and refused too.
- Physics: an odometry increment beyond what ``max_vel`` allows over its tick gap
  (``guard.WheelLimit``) is refused, never integrated (``odometry.RunReckoner`` decides, and
  follows a jump only when ``RESYNC`` messages in a row agree with it).
- The world: map points and the grid stay within ``guard.Extent`` of ``WorldInfo``.
- Memory: sweeps waiting for their odometry are capped (``MAX_WAITING``).
Every refusal goes to ``reject(msg, reason)`` (the service passes ``Inbox.reject``) and is
counted in ``refused`` by kind.

Odom and sonar arrive on separate subscriptions, so they are paired by tick: a sweep waits for
the odometry of its own tick (at most ``PAIR_WINDOW`` ticks, then it is counted and dropped).
"""

from __future__ import annotations

import logging
import math
import threading
from collections import Counter
from dataclasses import dataclass

import numpy as np
from brooks.services.mapper.grid import GridPoints, OccupancyGrid
from brooks.services.mapper.guard import Extent, WheelLimit
from brooks.services.mapper.odometry import RunReckoner, warn
from brooks.services.mapper.points import PointBatcher, echo_points
from brooks.services.mapper.ransac import LineMap

from brooks.messages import MapLines, MapPoints, MapSnapshot, Odom, Pose, RobotInfo, Sonar
from brooks.ticks import AHEAD_, FRESH, NEW, OK, OLD, TickGate

log = logging.getLogger("brooks.mapper")

PAIR_WINDOW = 1000
"""Ticks a sonar sweep (or a pose) is kept waiting for its partner. Odometry and sonar arrive on
separate subscriber threads, and on a loaded machine one can lag the other by over 100 ms, which
in a fast lock-step run is more than 50 ticks; 1000 poses cost a few tens of kB."""

MAX_WAITING = 1000
"""Sweeps kept waiting for odometry at most (the oldest goes first): 16 ranges each, < 1 MB."""


STILL_M = 0.002
"""m: a used sweep needs the dead-reckoned pose to have moved this far (or turned ``STILL_RAD``)
since the last used one. A robot standing still sees the same walls again, and its sonar noise
(0.01 m) made new points of every echo of every sweep for ever; its encoders do not move, so
its dead-reckoned pose stays exactly put. The bound is far below the slowest drive (wander's
0.05 m/s moves 0.01 m per used sweep), so a moving robot maps as before."""
STILL_RAD = math.radians(0.2)
"""rad, the turn that also makes a sweep new (see ``STILL_M``)."""

GRID_CONE_DEG = 30.0
"""degrees, the default beam width of the grid's sonar model (``--grid-cone``)."""


@dataclass
class MapperOptions:
    """What ``brooks mapper``'s flags set (the flags' defaults are these)."""

    robot: str = "r0"
    batch: int = 5  # points per MapPoints batch
    every: int = 2  # use every n-th sonar sweep
    max_range: float = 5.0  # m, echoes at or beyond this are no points
    line_every: int = 10  # ticks between MapLines publications (when lines changed)
    midpoint: bool = False  # midpoint-heading dead reckoning instead of the report's formula
    seed: int = 0  # random seed of RANSAC
    grid: bool = True  # points through the cone-model occupancy grid (False: the report's points)
    grid_res: float = 0.05  # m, grid cell size
    grid_cone: float = math.radians(GRID_CONE_DEG)  # rad, beam width of the grid's sensor model


class Mapper:
    """Feed it ``on_odom`` / ``on_sonar``; it returns the messages to publish.

    ``world`` (a ``WorldInfo``) bounds the map; ``dt`` (s) is the control period the wheel limit
    is computed for; ``reject(msg, reason)`` is told about every refused message."""

    def __init__(
        self,
        info: RobotInfo,
        options: MapperOptions,
        world=None,
        dt: float | None = None,
        reject=None,
        gate: TickGate | None = None,
    ):
        self.info, self.opt = info, options
        self.wheels = WheelLimit(info, dt or (world.dt if world is not None else 0.1))
        start = (info.start_x, info.start_y)
        self.extent = None if world is None else Extent.of_world(world, start, info.max_range)
        self.odo = RunReckoner(info, self.wheels, self.extent, options.midpoint)
        self.batcher = PointBatcher(
            info.sonar_x,
            info.sonar_y,
            info.sonar_heading,
            info.max_range,
            options.max_range,
            options.batch,
            options.every,
        )
        self.gridpts = None
        if options.grid:
            bounds = None if self.extent is None else self.extent.bounds
            grid = OccupancyGrid(res=options.grid_res, cone=options.grid_cone, bounds=bounds)
            self.gridpts = GridPoints(
                info.sonar_x, info.sonar_y, info.sonar_heading, self.batcher.max_range, grid
            )
        self.lines = LineMap(seed=options.seed)
        self.lock = threading.Lock()  # the snapshot queryable reads from Zenoh's thread
        self.gate = gate or TickGate()
        self._reject = reject
        self.refused: Counter = Counter()  # refused messages by kind (a fixed set of words)
        self.seq = 0  # next batch number
        self.epoch = 0  # the run the newest odometry came from
        self.tick = -1  # newest odometry tick of this run (-1: dead reckoning not started)
        self.t = 0.0  # s, its time
        self.mapped = -1  # newest sweep whose points are in the map (what snapshots report)
        self.unpaired = 0  # sweeps dropped for want of odometry
        self.outside = 0  # points dropped for lying outside the world's extent
        self.resets = 0  # runs ended by a new epoch
        self.reloaded = 0  # points read back from the store
        self._sweeps = 0  # sonar sweeps seen
        self.still = 0  # sweeps skipped because the robot had not moved since the last used one
        self._used_pose: tuple[float, float, float] | None = None  # pose of the last used sweep
        self._poses: dict[int, tuple[float, float, float]] = {}
        self._sonar: dict[int, Sonar] = {}
        self._swept: dict[int, None] = {}  # ticks whose sweep is mapped (ordered, recent)
        self._lines_dirty = False
        self._lines_tick = -(10**9)

    # --- input -------------------------------------------------------------------------------
    def on_odom(self, odom: Odom) -> list:
        """Dead-reckon; returns ``[Pose, *MapPoints]`` (points if a sweep was waiting)."""
        if not self._admit(odom, "odom"):
            return []
        refusal = self.odo.feed(odom)
        if refusal is not None:
            return self._refuse(odom, *refusal)
        if self.odo.went_back:  # the newest tick was a lie: forget what came after this one
            for d in (self._poses, self._swept, self._sonar):
                for k in [k for k in d if k > odom.tick]:
                    del d[k]
        self.epoch, self.tick, self.t = odom.epoch, odom.tick, odom.t
        x, y, th = pose = self.dr.pose
        self._poses[odom.tick] = pose
        out: list = [Pose(self.opt.robot, odom.tick, odom.t, x, y, th, epoch=odom.epoch)]
        sweep = self._sonar.pop(odom.tick, None)
        if sweep is not None:
            out += self._points(sweep, pose)
        self._expire()
        return out

    def on_sonar(self, sonar: Sonar) -> list:
        """Map one sweep; returns the finished MapPoints batches."""
        if len(sonar.ranges) != len(self.info.sonar_x):
            why = f"{len(sonar.ranges)} ranges for {len(self.info.sonar_x)} transducers"
            return self._refuse(sonar, "shape", why)
        if not self._admit(sonar, "sonar"):
            return []
        if sonar.tick in self._swept or sonar.tick in self._sonar:
            return self._refuse(sonar, "duplicate", f"sonar tick {sonar.tick} seen already")
        pose = self._poses.get(sonar.tick)
        if pose is not None:
            return self._points(sonar, pose)
        if 0 <= self.tick and sonar.tick <= self.tick:  # its odometry was refused or lost
            self._unpaired(sonar.tick)
            return []
        self._sonar[sonar.tick] = sonar
        self._expire()
        return []

    def _admit(self, msg, stream: str) -> bool:
        """The robot and the epoch/tick rule; ``NEW`` ends the current run."""
        if msg.robot != self.opt.robot:
            self._refuse(msg, "robot", f"{stream} for robot {msg.robot!r}")
            return False
        verdict = self.gate.admit(msg.epoch, msg.tick)
        if verdict == OK and self._legacy_reset(msg):
            verdict = NEW
        if verdict in (OLD, AHEAD_):
            why = (
                f"{stream} epoch {msg.epoch} tick {msg.tick}: {verdict} "
                f"(run {self.gate.epoch}, newest tick {self.gate.tick})"
            )
            self._refuse(msg, verdict, why)
            return False
        if verdict == NEW and (self.tick >= 0 or self._poses or self._sonar):
            self._new_run(msg)
        return True

    def _legacy_reset(self, msg) -> bool:
        """An unmarked simulator (epoch 0: before run epochs) resets by starting again at tick
        0; an odometry tick of epoch 0 that far below the newest is taken as a new run."""
        return (
            msg.epoch == 0
            and isinstance(msg, Odom)
            and msg.tick <= FRESH
            and self.tick > msg.tick + FRESH
        )

    def _refuse(self, msg, kind: str, why: str) -> list:
        self.refused[kind] += 1
        if self._reject is not None:
            self._reject(msg, why)
        return []

    # --- runs and dead reckoning ---------------------------------------------------------------
    def _new_run(self, msg) -> None:
        """A reset or a simulator restart: forget the run's pairing state, keep the map."""
        self.resets += 1
        self.odo.end_run()
        warn(
            "run",
            "new run (epoch %d at tick %d, was epoch %d at tick %d): dead reckoning restarts",
            msg.epoch,
            msg.tick,
            self.epoch,
            self.tick,
        )
        self.tick = -1
        self._poses.clear()
        self._sonar.clear()
        self._swept.clear()
        self._used_pose = None
        self._lines_tick = -(10**9)
        with self.lock:
            self.mapped = -1

    @property
    def dr(self):
        """The dead reckoner (its ``pose``)."""
        return self.odo.dr

    @property
    def resyncs(self) -> int:
        """Jumps in the encoders that dead reckoning followed (re-anchorings)."""
        return self.odo.resyncs

    # --- output ------------------------------------------------------------------------------
    def lines_due(self, tick: int | None = None, t: float | None = None) -> MapLines | None:
        """All lines, if they changed and ``line_every`` ticks have passed since the last ones
        (``tick`` and ``t`` default to the newest odometry's: never a message's own claim)."""
        tick = self.tick if tick is None else tick
        t = self.t if t is None else t
        if not self._lines_dirty or tick - self._lines_tick < self.opt.line_every:
            return None
        self._lines_dirty, self._lines_tick = False, tick
        with self.lock:
            flat = self.lines.segments().ravel().tolist()
        return MapLines(self.opt.robot, max(tick, 0), t, flat, epoch=self.epoch)

    def snapshot(self) -> MapSnapshot:
        """Every point and line so far."""
        with self.lock:
            xy = self.lines.xy.ravel().tolist()
            flat = self.lines.segments().ravel().tolist()
            seq = self.seq - 1
            return MapSnapshot(self.opt.robot, max(self.mapped, 0), seq, xy, flat, self.epoch)

    def preload(self, batches: list[MapPoints]) -> int:
        """Put stored batches back into the map (lines rebuilt from their points); later batches
        are numbered after them. Returns the points kept (those outside the world are not)."""
        if not batches:
            return 0
        xy = np.array([v for b in batches for v in b.xy], dtype=float).reshape(-1, 2)
        keep = self._inside(xy)
        with self.lock:
            self.lines.add(xy[keep], extract=True)
            self.seq = max(self.seq, max(b.seq for b in batches) + 1)
            self._lines_dirty = True
        self.reloaded = int(keep.sum())
        return self.reloaded

    def _inside(self, xy: np.ndarray) -> np.ndarray:
        if self.extent is None:
            return np.isfinite(xy).all(axis=1)
        keep = self.extent.contains(xy)
        self.outside += int((~keep).sum())
        return keep

    def _points(self, sonar: Sonar, pose) -> list[MapPoints]:
        try:
            return self._map_sweep(sonar, pose)
        finally:
            self._swept[sonar.tick] = None
            with self.lock:
                self.mapped = max(self.mapped, sonar.tick)

    def _moved(self, pose) -> bool:
        """Whether ``pose`` is far enough from the last used sweep's to map (``STILL_M``)."""
        last = self._used_pose
        if last is None:
            return True
        turn = abs((pose[2] - last[2] + math.pi) % (2 * math.pi) - math.pi)
        return math.hypot(pose[0] - last[0], pose[1] - last[1]) >= STILL_M or turn >= STILL_RAD

    def _map_sweep(self, sonar: Sonar, pose) -> list[MapPoints]:
        self._sweeps += 1
        if (self._sweeps - 1) % self.opt.every:
            return []
        if not self._moved(pose):  # standing still: the same view again adds nothing
            self.still += 1
            return []
        if self.gridpts is None:
            i = self.info
            world, idx = echo_points(
                pose, i.sonar_x, i.sonar_y, i.sonar_heading, sonar.ranges, self.batcher.max_range
            )
        else:
            world, idx = self.gridpts.add(pose, sonar.ranges)
        self._used_pose = pose
        keep = self._inside(world)
        batches = self.batcher.push(world[keep], idx[keep])
        out = []
        for flat in batches:
            out.append(MapPoints(self.opt.robot, sonar.tick, sonar.t, self.seq, flat, sonar.epoch))
            self.seq += 1
        if batches:  # one line update per sweep: the per-call cost dominates small batches
            with self.lock:
                self._lines_dirty |= self.lines.add([v for flat in batches for v in flat])
        return out

    def _unpaired(self, tick: int) -> None:
        self.unpaired += 1
        if self.unpaired <= 10 or self.unpaired % 100 == 0:
            log.warning("dropped sonar tick %d: no odometry for it (#%d)", tick, self.unpaired)

    def _expire(self) -> None:
        old = self.tick - PAIR_WINDOW
        for tick in [k for k in self._sonar if k < old]:
            del self._sonar[tick]
            self._unpaired(tick)
        while len(self._sonar) > MAX_WAITING:
            tick = min(self._sonar)
            del self._sonar[tick]
            self._unpaired(tick)
        for d in (self._poses, self._swept):  # both filled in rising tick order
            while d and (next(iter(d)) < old or len(d) > PAIR_WINDOW + 1):
                del d[next(iter(d))]
