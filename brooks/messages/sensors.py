"""What the simulator publishes about each robot every tick: sonar, odometry and ground truth."""

from __future__ import annotations

from brooks.codec import DecodeError, message

MAX_RANGE = 100.0
"""m: the longest sonar range a Sonar may claim (real ones are 5 m)."""


@message
class Sonar:
    """One sweep of the ring: ``ranges[i]`` is transducer i's echo range, m, from its face.

    A reading equal to ``max_range`` means no echo. Transducer poses are in ``RobotInfo``.
    """

    robot: str
    tick: int
    t: float  # s, sim time
    ranges: list[float]  # m, one per transducer
    max_range: float  # m
    epoch: int = 0  # the simulator's run mark (docs/protocol.md, "Run epochs")

    def validate(self):
        """Refuse a max_range outside (0, MAX_RANGE] m, 0 or over 64 readings, or one
        outside [0, max_range]."""
        if not 0.0 < self.max_range <= MAX_RANGE:
            raise DecodeError(f"max_range: {self.max_range} m outside (0, {MAX_RANGE}]")
        if not 1 <= len(self.ranges) <= 64:
            raise DecodeError(f"ranges: {len(self.ranges)} readings, expected 1-64")
        if not all(0.0 <= r <= self.max_range for r in self.ranges):
            raise DecodeError("ranges: a reading outside [0, max_range]")


@message
class Odom:
    """The robot's own odometry (with its error model) and its cumulative encoder counts."""

    robot: str
    tick: int
    t: float  # s
    x: float  # m, world frame, starts at the true start pose
    y: float  # m
    theta: float  # rad, counter-clockwise, wrapped to [-pi, pi)
    v: float  # m/s, measured forward velocity
    w: float  # rad/s, measured rotational velocity
    left_ticks: int  # cumulative encoder ticks of the left wheel
    right_ticks: int  # cumulative encoder ticks of the right wheel
    stall: bool  # True while the robot pushes against an obstacle
    epoch: int = 0  # the simulator's run mark


@message
class Truth:
    """Ground truth, for the dashboard and metrics only, never for control."""

    robot: str
    tick: int
    t: float  # s
    x: float  # m
    y: float  # m
    theta: float  # rad
    v: float  # m/s
    w: float  # rad/s
    clearance: float  # m, robot body to the nearest obstacle (negative when overlapping)
    collided: bool  # True when the body touched an obstacle during this tick
    epoch: int = 0  # the simulator's run mark
