"""The pure simulator: robots r0..r{N-1} in one pymunk world, stepped one control period at a time.

No Zenoh here: ``step(commands)`` advances ``dt`` s in ``substeps`` physics steps, then senses;
``odom``, ``sonar`` and ``truth`` return the current tick's messages. One numpy Generator seeded
with ``seed`` drives every random draw (odometry error, sonar noise) in a fixed order, so the same
seed and the same commands give the same run.

Each run carries an ``epoch`` (docs/protocol.md, "Run epochs"): a random mark, new at every
``reset()``, stamped on every Odom, Sonar and Truth (the service adds it to the Clock). It comes
from ``secrets``, not the Generator, so it changes no draw: a seed's run is the same whatever its
epoch. ``teleport`` refuses a pose outside the world or overlapping anything (``TeleportError``).
"""

from __future__ import annotations

import math
import secrets
from dataclasses import dataclass, field

import numpy as np
import pymunk
from brooks.services.sim.placement import place_robots
from brooks.services.sim.robot import ROBOT, Robot
from brooks.services.sim.sonar import SonarModel, SonarParams
from brooks.services.sim.world import WALL, World

from brooks.geometry import wrap
from brooks.mapfile import MapData
from brooks.messages import Command, Odom, RobotInfo, Sonar, Truth, WorldInfo
from brooks.robots import get_model

COLLISION_SLOP = 0.001
"""m: overlap pymunk tolerates; a resting contact keeps reporting, so the stall flag holds."""

FREE_MARGIN = 0.05
"""m: extra clearance demanded before a tick skips pymunk (see ``Simulator.step``)."""

CLEARANCE_MAX = 1000.0
"""m: the largest ``Truth.clearance`` reported. With nothing to measure against (a map with no
walls or points and one robot) the distance is infinite, which no message may carry."""


class TeleportError(ValueError):
    """A teleport target the world cannot take: not finite, outside it, or overlapping."""


def new_epoch(old: int | None = None) -> int:
    """A random run mark in [1, 2**31], different from ``old``; never drawn from the RNG."""
    while True:
        epoch = secrets.randbits(31) + 1
        if epoch != old:
            return epoch


@dataclass
class SimConfig:
    """Everything that shapes a run; SI units."""

    model: str = "peoplebot"
    robots: int = 1
    seed: int = 0
    dt: float = 0.1  # s, control period (one tick)
    substeps: int = 10  # physics steps per tick
    watchdog: float = 0.5  # s of sim time after which a command is stale
    odom_error: float | None = None  # fraction; None: the model's (MobileSim 0.0075)
    start: tuple[float, float, float] | None = None  # r0's pose; None: the map's start pose
    sonar: SonarParams = field(default_factory=SonarParams)

    def __post_init__(self):
        if self.robots < 1 or self.dt <= 0 or self.substeps < 1 or self.watchdog <= 0:
            raise ValueError("robots >= 1, dt > 0, substeps >= 1, watchdog > 0")
        if self.odom_error is not None and not 0.0 <= self.odom_error < 1.0:
            raise ValueError("odom_error must be in [0, 1)")


class Simulator:
    """Several robots in one world; see the module docstring."""

    def __init__(self, data: MapData, config: SimConfig | None = None, epoch: int | None = None):
        """``epoch``: the first run's mark (tests); None draws one (``new_epoch``)."""
        self.config = config or SimConfig()
        self.model = get_model(self.config.model)
        self.world = World(data)
        self.names = [f"r{i}" for i in range(self.config.robots)]
        start = self.config.start or data.start_pose()
        self.starts = place_robots(self.world, start, self.config.robots, self.model.radius)
        self.sonar_model = SonarModel(self.model.sonar, self.config.sonar)
        self._radii = np.full(self.config.robots, self.model.radius)
        self.rejected = 0
        self.watchdog_events: list[tuple[str, bool, int]] = []
        """(robot, held, tick): the watchdog stopped (held) or released a robot at a step from
        ``tick``; the service logs and clears them."""
        self.epoch = _check_epoch(epoch) if epoch is not None else new_epoch()
        self.extent = _extent(self.world, self.starts, self.model.radius)
        self._build()

    def _build(self) -> None:
        cfg = self.config
        self.rng = np.random.default_rng(cfg.seed)
        self.space = pymunk.Space()
        self.space.collision_slop = COLLISION_SLOP
        self.space.iterations = 5
        self.world.add_to(self.space)
        err = self.model.odom_error if cfg.odom_error is None else cfg.odom_error
        self.robots = {
            n: Robot(n, self.model, p, err) for n, p in zip(self.names, self.starts, strict=True)
        }
        for r in self.robots.values():
            self.space.add(r.body, r.shape)
        self.space.on_collision(ROBOT, WALL, pre_solve=_on_wall)
        self.space.on_collision(ROBOT, ROBOT, pre_solve=_on_robot)
        self.tick = 0
        self._sense()

    @property
    def t(self) -> float:
        """Sim time, s."""
        return self.tick * self.config.dt

    # --- control -------------------------------------------------------------------------------
    def command(self, cmd: Command) -> bool:
        """Apply a command now; False (and counted) for an unknown robot or non-finite values."""
        robot = self.robots.get(cmd.robot)
        values = [cmd.v, cmd.heading or 0.0, cmd.rot_vel or 0.0]
        if robot is None or not all(math.isfinite(v) for v in values):
            self.rejected += 1
            return False
        robot.set_command(cmd, self.t)
        return True

    def step(self, commands: dict[str, Command] | list[Command] | None = None) -> None:
        """Apply ``commands`` (newest per robot), advance one control period, then sense."""
        for cmd in commands.values() if isinstance(commands, dict) else commands or ():
            self.command(cmd)
        cfg = self.config
        h = cfg.dt / cfg.substeps
        robots = list(self.robots.values())
        before = [r.pose for r in robots]
        for r in robots:
            r.stall = r.collided = False
        stale = [r.stale(self.t, cfg.watchdog) for r in robots]
        for r, old in zip(robots, stale, strict=True):
            if old != r.held:  # the watchdog took hold of the robot, or let it go
                r.held = old
                self.watchdog_events.append((r.name, old, self.tick))
        # Bodies can close by at most 2 * max_vel * dt in a tick: if every robot is further
        # than that from everything, nothing can touch and pymunk has nothing to do.
        if self.clearance().min() > 2.0 * self.model.max_vel * cfg.dt + FREE_MARGIN:
            for r, old in zip(robots, stale, strict=True):
                r.coast(h, cfg.substeps, old)
        else:
            for _ in range(cfg.substeps):
                for r, old in zip(robots, stale, strict=True):
                    r.drive(h, old)
                self.space.step(h)
                for r in robots:
                    r.settle()
        for r, (x0, y0, a0) in zip(robots, before, strict=True):
            x1, y1, a1 = r.pose
            mid = (a0 + a1) / 2.0
            ds = (x1 - x0) * math.cos(mid) + (y1 - y0) * math.sin(mid)
            r.odom.update(ds, a1 - a0, cfg.dt, self.rng)
            r.true_v, r.true_w = ds / cfg.dt, (a1 - a0) / cfg.dt
        self.tick += 1
        self._sense()

    def reset(self, epoch: int | None = None) -> None:
        """Back to tick 0 in a new epoch (``epoch``, or a fresh random one): start poses, fresh
        odometry, every robot's command dropped, the RNG reseeded."""
        self.epoch = _check_epoch(epoch) if epoch is not None else new_epoch(self.epoch)
        self._build()

    def teleport_problem(self, robot: str, x: float, y: float, theta: float) -> str | None:
        """Why ``robot`` cannot be put at (x, y, theta), or None when it can: the pose must be
        finite, inside ``extent`` and leave the body a clearance > 0 from every wall, point
        and other robot. Reads nothing random, changes nothing."""
        if robot not in self.robots:
            return f"unknown robot {robot!r}"
        if not all(math.isfinite(v) for v in (x, y, theta)):
            return "pose not finite"
        x0, y0, x1, y1 = self.extent
        if not (x0 <= x <= x1 and y0 <= y <= y1):
            return (
                f"({x:.6g}, {y:.6g}) is outside the world "
                f"(x {x0:.3f}..{x1:.3f} m, y {y0:.3f}..{y1:.3f} m)"
            )
        radius = self.model.radius
        wall = float(self.world.distance(np.array([[x, y]]))[0]) - radius
        if not wall > 0.0:
            return f"({x:.3f}, {y:.3f}) overlaps an obstacle (clearance {wall:.3f} m)"
        for name, other in self.robots.items():
            if name != robot:
                ox, oy, _ = other.pose
                gap = math.hypot(ox - x, oy - y) - 2.0 * radius
                if not gap > 0.0:
                    return f"({x:.3f}, {y:.3f}) overlaps robot {name} (clearance {gap:.3f} m)"
        return None

    def teleport(self, robot: str, x: float, y: float, theta: float) -> None:
        """Move a robot (at rest) to a pose; its odometry does not notice, as when picked up.
        ``TeleportError`` (and nothing moves) when ``teleport_problem`` names a reason."""
        problem = self.teleport_problem(robot, x, y, theta)
        if problem is not None:
            raise TeleportError(f"teleport refused: {problem}")
        r = self.robots[robot]
        r.place(x, y, wrap(theta))
        r.clear_command()
        self.space.reindex_shapes_for_body(r.body)
        self._sense()

    # --- sensing ---------------------------------------------------------------------------
    def _sense(self) -> None:
        robots = list(self.robots.values())
        self._poses = poses = np.array([r.pose for r in robots])
        w = self.world
        reach = self.config.sonar.max_range + self.sonar_model.ring
        self._ranges = self.sonar_model.ranges(
            poses, self._radii, w.walls, w.points, w.point_radius, self.rng, w.sonar_index(reach)
        )
        self._clearance = None  # computed when first asked: the sonar can leave before it
        self._index = {r.name: i for i, r in enumerate(robots)}

    def clearance(self) -> np.ndarray:
        """This tick's ground-truth clearance (N,), m: body edge to the nearest obstacle, at
        most ``CLEARANCE_MAX``."""
        if self._clearance is None:
            poses, n = self._poses, len(self._poses)
            clear = self.world.distance(poses[:, :2]) - self.model.radius
            if n > 1:
                d = poses[:, None, :2] - poses[None, :, :2]
                dist = np.sqrt((d * d).sum(axis=2)) + np.diag(np.full(n, np.inf))
                clear = np.minimum(clear, dist.min(axis=1) - 2.0 * self.model.radius)
            self._clearance = np.minimum(clear, CLEARANCE_MAX)
        return self._clearance

    def ranges(self) -> np.ndarray:
        """This tick's sonar ranges (N, 16), m, robots in ``names`` order."""
        return self._ranges

    def sonar(self, robot: str) -> Sonar:
        """This tick's ``Sonar`` of ``robot``: the 16 ranges, m."""
        rs = self._ranges[self._index[robot]]
        return Sonar(
            robot=robot,
            tick=self.tick,
            t=self.t,
            ranges=[float(v) for v in rs],
            max_range=self.config.sonar.max_range,
            epoch=self.epoch,
        )

    def odom(self, robot: str) -> Odom:
        """This tick's ``Odom`` of ``robot``: dead-reckoned pose, velocities, encoders, stall."""
        r = self.robots[robot]
        o = r.odom
        left, right = o.ticks
        return Odom(
            robot=robot,
            tick=self.tick,
            t=self.t,
            x=o.x,
            y=o.y,
            theta=o.theta,
            v=o.v,
            w=o.w,
            left_ticks=left,
            right_ticks=right,
            stall=r.stall,
            epoch=self.epoch,
        )

    def truth(self, robot: str) -> Truth:
        """This tick's ``Truth`` of ``robot``: true pose and velocities, clearance m, contact."""
        r = self.robots[robot]
        x, y, a = r.pose
        return Truth(
            robot=robot,
            tick=self.tick,
            t=self.t,
            x=x,
            y=y,
            theta=wrap(a),
            v=r.true_v,
            w=r.true_w,
            clearance=float(self.clearance()[self._index[robot]]),
            collided=r.collided,
            epoch=self.epoch,
        )

    def robot_info(self, robot: str) -> RobotInfo:
        """``robot``'s ``RobotInfo``: the model's geometry and limits and its start pose."""
        x, y, a = self.robots[robot].start
        return self.model.info(robot, (x, y, wrap(a)), self.config.sonar.max_range)

    def world_info(self, mode: str = "lockstep") -> WorldInfo:
        """The ``WorldInfo`` served at ``<ns>/world``: walls, points, robots, dt s, clock mode."""
        return WorldInfo(
            name=self.world.name,
            walls=self.world.flat_walls(),
            points=self.world.flat_points(),
            robots=list(self.names),
            dt=self.config.dt,
            mode=mode,
        )


def _check_epoch(epoch: int) -> int:
    if type(epoch) is not int or not 1 <= epoch <= 2**53:
        raise ValueError(f"epoch must be an int in [1, 2**53], got {epoch!r}")
    return epoch


def _extent(world: World, starts, radius: float) -> tuple[float, float, float, float]:
    """(x0, y0, x1, y1) m: the bounding box of the walls, the points and the start poses, grown
    by one robot radius: where a teleport may put a robot."""
    xs = [p[0] for p in starts]
    ys = [p[1] for p in starts]
    if len(world.segments):
        xs += [world.segments[:, [0, 2]].min(), world.segments[:, [0, 2]].max()]
        ys += [world.segments[:, [1, 3]].min(), world.segments[:, [1, 3]].max()]
    if len(world.points):
        xs += [world.points[:, 0].min(), world.points[:, 0].max()]
        ys += [world.points[:, 1].min(), world.points[:, 1].max()]
    return (
        float(min(xs)) - radius,
        float(min(ys)) - radius,
        float(max(xs)) + radius,
        float(max(ys)) + radius,
    )


def _on_wall(arbiter: pymunk.Arbiter, space, data) -> None:
    """pymunk contact callback: note the normal (pointing into the wall) on the robot."""
    a, b = arbiter.shapes
    n = arbiter.normal
    if a.collision_type == ROBOT:
        a.robot.contacts.append((n.x, n.y))
    else:
        b.robot.contacts.append((-n.x, -n.y))


def _on_robot(arbiter: pymunk.Arbiter, space, data) -> None:
    a, b = arbiter.shapes
    n = arbiter.normal
    a.robot.contacts.append((n.x, n.y))
    b.robot.contacts.append((-n.x, -n.y))
