"""Dead reckoning from cumulative wheel-encoder ticks (the report's Figure 8), independent of the
simulator's own odometry.

With ``T1`` the right and ``T2`` the left wheel's tick increments since the last update, ``T_R``
ticks per revolution, wheel radius ``r_w`` and wheelbase ``L`` (all SI):

    d_theta = 2 pi (T1 - T2) r_w / (T_R L)
    d_x     = cos(theta) (T1 + T2) pi r_w / T_R
    d_y     = sin(theta) (T1 + T2) pi r_w / T_R

The report uses the heading *before* the step (``midpoint=False``, the default). ``midpoint=True``
uses ``theta + d_theta / 2`` instead, which is exact for a constant-curvature step up to second
order; at 10 Hz and PeopleBot speeds the two differ by well under a millimetre per step.
"""

from __future__ import annotations

import math

from brooks.geometry import wrap


class DeadReckoner:
    """Integrates encoder ticks into a pose (x m, y m, theta rad, world frame)."""

    def __init__(
        self,
        wheel_radius: float,
        wheelbase: float,
        ticks_per_rev: int,
        x: float = 0.0,
        y: float = 0.0,
        theta: float = 0.0,
        midpoint: bool = False,
    ):
        if wheel_radius <= 0 or wheelbase <= 0 or ticks_per_rev <= 0:
            raise ValueError("wheel_radius, wheelbase and ticks_per_rev must be positive")
        self.wheel_radius = wheel_radius
        self.wheelbase = wheelbase
        self.ticks_per_rev = ticks_per_rev
        self.midpoint = midpoint
        self.x, self.y, self.theta = x, y, wrap(theta)
        self._last: tuple[int, int] = (0, 0)  # the encoders read 0 at the start pose

    @classmethod
    def from_info(cls, info, midpoint: bool = False) -> DeadReckoner:
        """Build from a ``RobotInfo``: its wheel geometry and start pose."""
        return cls(
            info.wheel_radius,
            info.wheelbase,
            info.ticks_per_rev,
            info.start_x,
            info.start_y,
            info.start_theta,
            midpoint,
        )

    def reset(
        self, x: float, y: float, theta: float, left_ticks: int = 0, right_ticks: int = 0
    ) -> None:
        """Put the robot at a pose with the encoders reading the given counts."""
        self.x, self.y, self.theta = x, y, wrap(theta)
        self._last = (left_ticks, right_ticks)

    @property
    def pose(self) -> tuple[float, float, float]:
        """(x m, y m, theta rad), world frame."""
        return self.x, self.y, self.theta

    def update(self, left_ticks: int, right_ticks: int) -> tuple[float, float, float]:
        """Advance by the ticks counted since the last call; returns the new pose."""
        t2 = left_ticks - self._last[0]
        t1 = right_ticks - self._last[1]
        self._last = (left_ticks, right_ticks)
        r, tr = self.wheel_radius, self.ticks_per_rev
        d_theta = 2.0 * math.pi * (t1 - t2) * r / (tr * self.wheelbase)
        heading = self.theta + d_theta / 2.0 if self.midpoint else self.theta
        dist = (t1 + t2) * math.pi * r / tr
        self.x += math.cos(heading) * dist
        self.y += math.sin(heading) * dist
        self.theta = wrap(self.theta + d_theta)
        return self.pose
