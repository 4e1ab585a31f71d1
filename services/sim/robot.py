"""One simulated differential-drive robot: velocity ramps, heading control, contacts, odometry.

The robot is a pymunk circle (radius from the model, infinite moment) whose velocity is set every
physics sub-step, like MobileSim: translational and rotational velocity ramp toward the command
by the model's accel (speeding up) or decel (slowing down) times the sub-step, within the model's
limits. A heading command becomes a bounded rotational velocity that slows in time to stop on the
target. When a sub-step's contact shows the robot pushing into an obstacle it stops dead (v = 0)
and the stall flag is set. Odometry integrates each tick's true distance and turn with a uniform
+-``odom_error`` fraction error drawn per tick (MobileSim's model) and counts encoder ticks.
"""

from __future__ import annotations

import math

import numpy as np
import pymunk

from brooks.geometry import wrap
from brooks.messages import Command
from brooks.robots import RobotModel

ROBOT = 2
"""pymunk collision type of robot bodies."""


def ramp(current: float, target: float, accel: float, decel: float, dt: float) -> float:
    """Move ``current`` toward ``target`` by at most accel*dt (speeding up) or decel*dt."""
    speeding = abs(target) > abs(current) and current * target >= 0.0
    step = (accel if speeding else decel) * dt
    if abs(target - current) <= step:
        return target
    return current + math.copysign(step, target - current)


def heading_rate(error: float, max_rot_vel: float, rot_decel: float, dt: float) -> float:
    """Rotational velocity (rad/s) turning ``error`` rad: capped, and slow enough to stop on it."""
    mag = min(max_rot_vel, math.sqrt(2.0 * rot_decel * abs(error)), abs(error) / dt)
    return math.copysign(mag, error)


class Odometry:
    """Dead reckoning from each tick's measured distance and turn, plus encoder counts."""

    def __init__(self, model: RobotModel, x: float, y: float, theta: float, error: float):
        self.model = model
        self.error = error  # fraction, uniform +- of each tick's distance and turn
        self.reset(x, y, theta)

    def reset(self, x: float, y: float, theta: float) -> None:
        """Start over at pose (x m, y m, theta rad), at rest, with the encoder counts at 0."""
        self.x, self.y, self.theta = x, y, theta
        self.v = self.w = 0.0
        self.left = self.right = 0.0  # m of wheel travel, cumulative

    def update(self, ds: float, dtheta: float, dt: float, rng: np.random.Generator) -> None:
        """Advance by a tick's true distance ``ds`` m and turn ``dtheta`` rad, with error."""
        e = rng.uniform(-self.error, self.error, 2) if self.error > 0 else (0.0, 0.0)
        ds *= 1.0 + e[0]
        dtheta *= 1.0 + e[1]
        mid = self.theta + dtheta / 2.0
        self.x += ds * math.cos(mid)
        self.y += ds * math.sin(mid)
        self.theta = wrap(self.theta + dtheta)
        half = dtheta * self.model.wheelbase / 2.0
        self.left += ds - half
        self.right += ds + half
        self.v, self.w = ds / dt, dtheta / dt

    @property
    def ticks(self) -> tuple[int, int]:
        """Cumulative (left, right) encoder ticks."""
        m = self.model.metres_per_tick
        return round(self.left / m), round(self.right / m)


class Robot:
    """A robot's body, command state, contact flags and odometry."""

    def __init__(
        self, name: str, model: RobotModel, pose: tuple[float, float, float], odom_error: float
    ):
        self.name = name
        self.model = model
        self.body = pymunk.Body(1.0, math.inf)
        self.shape = pymunk.Circle(self.body, model.radius)
        self.shape.collision_type = ROBOT
        self.shape.friction = 0.0
        self.shape.elasticity = 0.0
        self.shape.robot = self  # lets the contact callback find us
        self.start = pose
        self.odom = Odometry(model, *pose, odom_error)
        self.place(*pose)
        self.clear_command()

    # --- state -------------------------------------------------------------------------------
    def place(self, x: float, y: float, theta: float) -> None:
        """Put the body at a pose, at rest (odometry is not told: the robot was picked up)."""
        self.body.position = (x, y)
        self.body.angle = theta
        self.body.velocity = (0.0, 0.0)
        self.body.angular_velocity = 0.0
        self.v = self.w = 0.0  # m/s, rad/s: the ramped velocities actually driven
        self.true_v = self.true_w = 0.0  # m/s, rad/s: last tick's measured true motion
        self._moved = True  # body velocity must be rewritten on the next sub-step
        self.stall = False
        self.collided = False
        self.contacts: list[tuple[float, float]] = []  # contact normals (into the obstacle)

    def clear_command(self) -> None:
        """Forget the command: zero targets, no heading target (the robot ramps to a stop)."""
        self.target_v = 0.0
        self.target_w = 0.0
        self.target_angle: float | None = None  # unwrapped body angle to turn to, rad
        self.cmd_t: float | None = None  # sim time the newest command arrived, s
        self.held = True  # the watchdog holds the robot: no command yet, or the newest is stale

    @property
    def pose(self) -> tuple[float, float, float]:
        """True (x m, y m, body angle rad, unwrapped) of the pymunk body."""
        p = self.body.position
        return p.x, p.y, self.body.angle

    def set_command(self, cmd: Command, t: float) -> None:
        """Take a command at sim time ``t``: clamp to the model's limits, fix the heading target."""
        m = self.model
        self.target_v = min(max(cmd.v, -m.max_vel), m.max_vel)
        if cmd.heading is not None:
            self.target_angle = self.body.angle + cmd.heading
            self.target_w = 0.0
        else:
            self.target_angle = None
            rot = cmd.rot_vel if cmd.rot_vel is not None else 0.0
            self.target_w = min(max(rot, -m.max_rot_vel), m.max_rot_vel)
        self.cmd_t = t

    # --- one physics sub-step ----------------------------------------------------------------
    def stale(self, t: float, watchdog: float) -> bool:
        """True when there is no command or the newest is ``watchdog`` s old at sim time ``t``."""
        return self.cmd_t is None or t - self.cmd_t >= watchdog - 1e-9

    def _ramped(self, a: float, h: float, stale: bool) -> tuple[float, float]:
        """This sub-step's (v, w): the command's targets reached through the ramps."""
        m = self.model
        if stale:
            tv = tw = 0.0
        elif self.target_angle is not None:
            tv = self.target_v
            tw = heading_rate(self.target_angle - a, m.max_rot_vel, m.rot_decel, h)
        else:
            tv, tw = self.target_v, self.target_w
        v = self.v if self.v == tv else ramp(self.v, tv, m.trans_accel, m.trans_decel, h)
        w = self.w if self.w == tw else ramp(self.w, tw, m.rot_accel, m.rot_decel, h)
        return v, w

    def drive(self, h: float, stale: bool) -> None:
        """Ramp toward the command (to a stop when ``stale``) and set the body's velocity."""
        a = self.body.angle
        v, w = self._ramped(a, h, stale)
        if v != self.v or w != 0.0 or self._moved:
            mid = a + w * h / 2.0  # heading at mid sub-step: the path follows the arc
            self.body.velocity = (v * math.cos(mid), v * math.sin(mid))
            self._moved = v != 0.0
        if w != self.w or w != 0.0:
            self.body.angular_velocity = w
        self.v, self.w = v, w

    def coast(self, h: float, substeps: int, stale: bool) -> None:
        """A whole tick far from every obstacle: the same ramps and integration as ``drive``
        plus a pymunk step (p += v h, a += w h), done here without pymunk, which is faster."""
        p = self.body.position
        x, y, a = p.x, p.y, self.body.angle
        for _ in range(substeps):
            v, w = self._ramped(a, h, stale)
            mid = a + w * h / 2.0
            x += v * math.cos(mid) * h
            y += v * math.sin(mid) * h
            a += w * h
            self.v, self.w = v, w
        self.body.position = (x, y)
        self.body.angle = a
        self._moved = True

    def settle(self) -> None:
        """After a sub-step: any contact marks ``collided``; pushing into one stops dead + stall."""
        if not self.contacts:
            return
        self.collided = True
        a = self.body.angle
        dx, dy = math.cos(a) * self.v, math.sin(a) * self.v
        if any(dx * nx + dy * ny > 0.0 for nx, ny in self.contacts):
            self.v = 0.0
            self.stall = True
        self._moved = True  # pymunk changed the body's velocity: rewrite it next sub-step
        self.contacts.clear()
