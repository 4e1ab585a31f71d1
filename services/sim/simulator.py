"""The pure simulator: robots r0..r{N-1} in one pymunk world, stepped one control period at a time.

No Zenoh here: ``step(commands)`` advances ``dt`` s in ``substeps`` physics steps, then senses;
``odom``, ``sonar`` and ``truth`` return the current tick's messages. One numpy Generator seeded
with ``seed`` drives every random draw (odometry error, sonar noise) in a fixed order, so the same
seed and the same commands give the same run.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pymunk

from brooks.mapfile import MapData
from brooks.messages import Command, Odom, RobotInfo, Sonar, Truth, WorldInfo
from brooks.robots import get_model
from services.sim.placement import place_robots
from services.sim.robot import ROBOT, Robot, wrap
from services.sim.sonar import SonarModel, SonarParams
from services.sim.world import WALL, World

COLLISION_SLOP = 0.001
"""m: overlap pymunk tolerates; a resting contact keeps reporting, so the stall flag holds."""

FREE_MARGIN = 0.05
"""m: extra clearance demanded before a tick skips pymunk (see ``Simulator.step``)."""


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

    def __init__(self, data: MapData, config: SimConfig | None = None):
        self.config = config or SimConfig()
        self.model = get_model(self.config.model)
        self.world = World(data)
        self.names = [f"r{i}" for i in range(self.config.robots)]
        start = self.config.start or data.start_pose()
        self.starts = place_robots(self.world, start, self.config.robots, self.model.radius)
        self.sonar_model = SonarModel(self.model.sonar, self.config.sonar)
        self._radii = np.full(self.config.robots, self.model.radius)
        self.rejected = 0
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

    def reset(self) -> None:
        """Back to tick 0: start poses, fresh odometry, no commands, the RNG reseeded."""
        self._build()

    def teleport(self, robot: str, x: float, y: float, theta: float) -> None:
        """Move a robot (at rest) to a pose; its odometry does not notice, as when picked up."""
        if not all(math.isfinite(v) for v in (x, y, theta)):
            raise ValueError("teleport: pose not finite")
        r = self.robots[robot]
        r.place(x, y, theta)
        r.clear_command()
        self.space.reindex_shapes_for_body(r.body)
        self._sense()

    # --- sensing ---------------------------------------------------------------------------
    def _sense(self) -> None:
        robots = list(self.robots.values())
        self._poses = poses = np.array([r.pose for r in robots])
        w = self.world
        self._ranges = self.sonar_model.ranges(
            poses, self._radii, w.walls, w.points, w.point_radius, self.rng
        )
        self._clearance = None  # computed when first asked: the sonar can leave before it
        self._index = {r.name: i for i, r in enumerate(robots)}

    def clearance(self) -> np.ndarray:
        """This tick's ground-truth clearance (N,), m: body edge to the nearest obstacle."""
        if self._clearance is None:
            poses, n = self._poses, len(self._poses)
            clear = self.world.distance(poses[:, :2]) - self.model.radius
            if n > 1:
                d = poses[:, None, :2] - poses[None, :, :2]
                dist = np.sqrt((d * d).sum(axis=2)) + np.diag(np.full(n, np.inf))
                clear = np.minimum(clear, dist.min(axis=1) - 2.0 * self.model.radius)
            self._clearance = clear
        return self._clearance

    def ranges(self) -> np.ndarray:
        """This tick's sonar ranges (N, 16), m, robots in ``names`` order."""
        return self._ranges

    def sonar(self, robot: str) -> Sonar:
        rs = self._ranges[self._index[robot]]
        return Sonar(
            robot=robot,
            tick=self.tick,
            t=self.t,
            ranges=[float(v) for v in rs],
            max_range=self.config.sonar.max_range,
        )

    def odom(self, robot: str) -> Odom:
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
        )

    def truth(self, robot: str) -> Truth:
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
        )

    def robot_info(self, robot: str) -> RobotInfo:
        x, y, a = self.robots[robot].start
        return self.model.info(robot, (x, y, wrap(a)), self.config.sonar.max_range)

    def world_info(self, mode: str = "lockstep") -> WorldInfo:
        return WorldInfo(
            name=self.world.name,
            walls=self.world.flat_walls(),
            points=self.world.flat_points(),
            robots=list(self.names),
            dt=self.config.dt,
            mode=mode,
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
