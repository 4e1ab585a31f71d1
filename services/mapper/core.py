"""The mapper's logic without transport: odometry and sonar in, pose, point batches and lines out.

Odom and sonar arrive on separate subscriptions, so they are paired by tick: a sweep waits for
the odometry of its own tick (at most ``PAIR_WINDOW`` ticks, then it is counted and dropped).
"""

from __future__ import annotations

import logging
import math
import threading
from dataclasses import dataclass

from brooks.messages import MapLines, MapPoints, MapSnapshot, Odom, Pose, RobotInfo, Sonar
from services.mapper.deadreckon import DeadReckoner
from services.mapper.grid import GridPoints, OccupancyGrid
from services.mapper.points import PointBatcher
from services.mapper.ransac import LineMap

log = logging.getLogger("brooks.mapper")

PAIR_WINDOW = 1000
"""Ticks a sonar sweep (or a pose) is kept waiting for its partner. Odometry and sonar arrive on
separate subscriber threads, and on a loaded machine one can lag the other by over 100 ms, which
in a fast lock-step run is more than 50 ticks; 1000 poses cost a few tens of kB."""


@dataclass
class MapperOptions:
    robot: str = "r0"
    batch: int = 5  # points per MapPoints batch
    every: int = 2  # use every n-th sonar sweep
    max_range: float = 5.0  # m, echoes at or beyond this are no points
    line_every: int = 10  # ticks between MapLines publications (when lines changed)
    midpoint: bool = False  # midpoint-heading dead reckoning instead of the seed's formula
    seed: int = 0  # RANSAC seed
    grid: bool = True  # points through the cone-model occupancy grid (False: the seed's points)
    grid_res: float = 0.05  # m, grid cell size
    grid_cone: float = math.radians(30.0)  # rad, beam width of the grid's sensor model


class Mapper:
    """Feed it ``on_odom`` / ``on_sonar``; it returns the messages to publish."""

    def __init__(self, info: RobotInfo, options: MapperOptions):
        self.info, self.opt = info, options
        self.dr = DeadReckoner.from_info(info, options.midpoint)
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
            self.gridpts = GridPoints(
                info.sonar_x,
                info.sonar_y,
                info.sonar_heading,
                self.batcher.max_range,
                OccupancyGrid(res=options.grid_res, cone=options.grid_cone),
            )
        self.lines = LineMap(seed=options.seed)
        self.lock = threading.Lock()  # the snapshot queryable reads from Zenoh's thread
        self.seq = 0  # next batch number
        self.tick = -1  # newest odometry tick
        self.mapped = -1  # newest sweep whose points are in the map (what snapshots report)
        self.unpaired = 0  # sweeps dropped for want of odometry
        self.resets = 0
        self._sweeps = 0  # sonar sweeps seen (grid path; the batcher counts its own)
        self._poses: dict[int, tuple[float, float, float]] = {}
        self._sonar: dict[int, Sonar] = {}
        self._lines_dirty = False
        self._lines_tick = -(10**9)

    def on_odom(self, odom: Odom) -> list:
        """Dead-reckon; returns ``[Pose, *MapPoints]`` (points if a sweep was waiting)."""
        if self.tick >= 0 and odom.tick == self.tick:
            return []  # a duplicate
        if self.tick < 0 or odom.tick < self.tick:
            self._restart(odom)
        else:
            self.dr.update(odom.left_ticks, odom.right_ticks)
        self.tick = odom.tick
        x, y, th = pose = self.dr.pose
        self._poses[odom.tick] = pose
        out: list = [Pose(self.opt.robot, odom.tick, odom.t, x, y, th)]
        sweep = self._sonar.pop(odom.tick, None)
        if sweep is not None:
            out += self._points(sweep, pose)
        self._expire()
        return out

    def on_sonar(self, sonar: Sonar) -> list:
        """Map one sweep; returns the finished MapPoints batches."""
        pose = self._poses.get(sonar.tick)
        if pose is None:
            self._sonar[sonar.tick] = sonar
            self._expire()
            return []
        return self._points(sonar, pose)

    def lines_due(self, tick: int, t: float) -> MapLines | None:
        """All lines, if they changed and ``line_every`` ticks have passed since the last ones."""
        if not self._lines_dirty or tick - self._lines_tick < self.opt.line_every:
            return None
        self._lines_dirty, self._lines_tick = False, tick
        with self.lock:
            flat = self.lines.segments().ravel().tolist()
        return MapLines(self.opt.robot, tick, t, flat)

    def snapshot(self) -> MapSnapshot:
        """Every point and line so far."""
        with self.lock:
            xy = self.lines.xy.ravel().tolist()
            flat = self.lines.segments().ravel().tolist()
            return MapSnapshot(self.opt.robot, max(self.mapped, 0), self.seq - 1, xy, flat)

    def _restart(self, odom: Odom) -> None:
        """First odometry, or the tick went backwards (a simulator reset)."""
        if self.tick >= 0:
            self.resets += 1
            log.warning(
                "odometry tick went back from %d to %d: restarting dead reckoning at the "
                "start pose",
                self.tick,
                odom.tick,
            )
            self._poses.clear()
            self._sonar.clear()
            with self.lock:
                self.mapped = -1
        if odom.tick == 0 or self.tick >= 0:
            i = self.info
            self.dr.reset(i.start_x, i.start_y, i.start_theta, odom.left_ticks, odom.right_ticks)
        else:  # joined a running simulation: all we can do is start from its odometry
            log.warning(
                "joined at tick %d: starting dead reckoning from the odometry pose", odom.tick
            )
            self.dr.reset(odom.x, odom.y, odom.theta, odom.left_ticks, odom.right_ticks)

    def _points(self, sonar: Sonar, pose) -> list[MapPoints]:
        try:
            return self._map_sweep(sonar, pose)
        finally:
            with self.lock:
                self.mapped = max(self.mapped, sonar.tick)

    def _map_sweep(self, sonar: Sonar, pose) -> list[MapPoints]:
        out = []
        if self.gridpts is None:
            batches = self.batcher.add(pose, sonar.ranges)
        else:
            self._sweeps += 1
            if (self._sweeps - 1) % self.opt.every:
                return []
            world, idx = self.gridpts.add(pose, sonar.ranges)
            batches = self.batcher.push(world, idx)
        for flat in batches:
            out.append(MapPoints(self.opt.robot, sonar.tick, sonar.t, self.seq, flat))
            self.seq += 1
        if batches:  # one line update per sweep: the per-call cost dominates small batches
            with self.lock:
                self._lines_dirty |= self.lines.add([v for flat in batches for v in flat])
        return out

    def _expire(self) -> None:
        old = self.tick - PAIR_WINDOW
        for tick in [k for k in self._sonar if k < old]:
            del self._sonar[tick]
            self.unpaired += 1
            if self.unpaired <= 10 or self.unpaired % 100 == 0:
                log.warning(
                    "dropped sonar tick %d: no odometry for it (%d so far)", tick, self.unpaired
                )
        for tick in [k for k in self._poses if k < old]:
            del self._poses[tick]
