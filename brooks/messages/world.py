"""Static descriptions (the world, each robot) and the simulation clock."""

from __future__ import annotations

from brooks.codec import DecodeError, message


@message
class RobotInfo:
    """A robot's model and start pose: what the behaviours and the mapper need to know."""

    robot: str
    model: str
    radius: float  # m
    wheelbase: float  # m
    wheel_radius: float  # m
    ticks_per_rev: int
    max_vel: float  # m/s
    max_rot_vel: float  # rad/s
    sonar_x: list[float]  # m, transducer positions in the robot frame
    sonar_y: list[float]  # m
    sonar_heading: list[float]  # rad
    max_range: float  # m
    start_x: float  # m
    start_y: float  # m
    start_theta: float  # rad

    def validate(self):
        """Refuse sonar pose lists of different lengths."""
        n = len(self.sonar_x)
        if len(self.sonar_y) != n or len(self.sonar_heading) != n:
            raise DecodeError("sonar_x, sonar_y and sonar_heading differ in length")


@message
class WorldInfo:
    """The world being simulated: walls as flat ``[x1, y1, x2, y2, ...]``, obstacle points, m."""

    name: str
    walls: list[float]
    points: list[float]
    robots: list[str]
    dt: float  # s, control period
    mode: str  # "realtime" or "lockstep"

    MAX_BYTES = 8 << 20  # the transport's limit (brooks.bus.MAX_MESSAGE) less headroom

    def validate(self):
        """Refuse walls or points that are not whole (4 and 2 numbers each)."""
        if len(self.walls) % 4 or len(self.points) % 2:
            raise DecodeError("walls or points: wrong length")


@message
class Clock:
    """Published once per tick, after the robots' sensor messages."""

    tick: int
    t: float  # s, sim time = tick * dt
    mode: str
    speed: float  # real-time factor asked for (lock-step: 0)
    paused: bool
    epoch: int = 0  # the run mark: new at every start, reset and simulator restart
