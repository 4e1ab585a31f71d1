"""Robot models from ARIA's parameter files, in SI units (m, rad, s).

Numbers come from ARIA's robot parameter files ``p3dx.p`` and ``peoplebot-sh.p`` and from
MobileSim's ``max_speed`` (docs/simulator.md lists them). ARIA's mm and degrees are converted
here, once.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

# The 16-transducer lower ring, identical in ARIA and MobileSim: x, y in mm, heading in degrees.
_SONAR_RING_MM_DEG = (
    (69, 136, 90),
    (114, 119, 50),
    (148, 78, 30),
    (166, 27, 10),
    (166, -27, -10),
    (148, -78, -30),
    (114, -119, -50),
    (69, -136, -90),
    (-157, -136, -90),
    (-203, -119, -130),
    (-237, -78, -150),
    (-255, -27, -170),
    (-255, 27, 170),
    (-237, 78, 150),
    (-203, 119, 130),
    (-157, 136, 90),
)

SONAR_RING = tuple((x / 1000.0, y / 1000.0, math.radians(h)) for x, y, h in _SONAR_RING_MM_DEG)
"""Transducer poses (x m, y m, heading rad) in the robot frame, x forward, y left."""


@dataclass(frozen=True)
class RobotModel:
    """Geometry and motion limits of one robot type; all SI."""

    name: str
    radius: float  # m, body radius used for collisions, clearance and the mapper's R
    length: float  # m
    width: float  # m
    wheelbase: float  # m, distance between the wheels (ARIA: 2 / DiffConvFactor)
    wheel_radius: float  # m
    ticks_per_rev: int  # encoder ticks per wheel revolution
    max_vel: float  # m/s, forward speed limit
    max_rot_vel: float  # rad/s
    trans_accel: float  # m/s^2
    trans_decel: float  # m/s^2
    rot_accel: float  # rad/s^2
    rot_decel: float  # rad/s^2
    odom_error: float  # fraction: uniform +- of each step's distance and turn (MobileSim 0.0075)
    sonar: tuple[tuple[float, float, float], ...] = SONAR_RING
    sonar_max_range: float = 5.0  # m, measured from the transducer face

    def info(
        self,
        robot: str,
        start: tuple[float, float, float] = (0.0, 0.0, 0.0),
        max_range: float | None = None,
    ):
        """This model as the ``RobotInfo`` message of robot ``robot`` starting at ``start``."""
        from brooks.messages import RobotInfo  # local: messages must not depend on robots

        return RobotInfo(
            robot=robot,
            model=self.name,
            radius=self.radius,
            wheelbase=self.wheelbase,
            wheel_radius=self.wheel_radius,
            ticks_per_rev=self.ticks_per_rev,
            max_vel=self.max_vel,
            max_rot_vel=self.max_rot_vel,
            sonar_x=[s[0] for s in self.sonar],
            sonar_y=[s[1] for s in self.sonar],
            sonar_heading=[s[2] for s in self.sonar],
            max_range=self.sonar_max_range if max_range is None else max_range,
            start_x=start[0],
            start_y=start[1],
            start_theta=start[2],
        )

    @property
    def metres_per_tick(self) -> float:
        """Wheel travel per encoder tick, m."""
        return 2.0 * math.pi * self.wheel_radius / self.ticks_per_rev


PEOPLEBOT = RobotModel(
    name="peoplebot",
    radius=0.340,
    length=0.513,
    width=0.425,
    wheelbase=2.0 / 6.0,  # DiffConvFactor 0.0060 per mm -> 333 mm
    wheel_radius=0.0975,
    ticks_per_rev=78_400,  # a logged PeopleBot reported 128 ticks/mm
    max_vel=0.75,
    max_rot_vel=1.74,
    trans_accel=0.3,
    trans_decel=0.6,
    rot_accel=1.74,
    rot_decel=1.74,
    odom_error=0.0075,
)

P3DX = RobotModel(
    name="p3dx",
    radius=0.250,
    length=0.511,
    width=0.425,
    wheelbase=2.0 / 5.6,  # DiffConvFactor 0.0056 per mm -> 357 mm
    wheel_radius=0.0975,
    ticks_per_rev=78_400,
    max_vel=1.0,
    max_rot_vel=1.74,
    trans_accel=0.3,
    trans_decel=0.6,
    rot_accel=1.74,
    rot_decel=1.74,
    odom_error=0.0075,
)

MODELS = {m.name: m for m in (PEOPLEBOT, P3DX)}


def get_model(name: str) -> RobotModel:
    """The robot model called ``name``; ValueError lists the known ones."""
    try:
        return MODELS[name]
    except KeyError:
        raise ValueError(f"unknown robot model {name!r}; known: {', '.join(MODELS)}") from None
