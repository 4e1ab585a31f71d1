"""limiter: a forward-speed limit from the front sonar clearance (ARIA's ArActionLimiterForwards).

ARIA's action looks at the range readings in a box ahead of the robot (as wide as the robot
times ``widthRatio``, as long as the slow distance), takes the distance to the closest one minus
half the robot's length, and sets only the *max velocity* channel: 0 closer than the stop
distance, ``slowSpeed * (d - stopDist) / (slowDist - stopDist)`` up to the slow distance, no
opinion beyond it. ARIA's defaults are stopDistance 250 mm, slowDistance 1000 mm, slowSpeed
200 mm/s and widthRatio 1; here they are 0.25 m, 1.0 m, 0.2 m/s and 1.0.

Two adaptations to Brooks' round body (the simulator's robot is a circle of ``radius``):
the box is ``width_ratio * radius`` to each side (ARIA: half the robot's width), and the
distance is the echo's distance from the body (``Observation.clearances``, as avoid and follow
measure), where ARIA subtracts half the robot's length from the distance to the centre.

Limits combine by the most restrictive value whatever the priority (the resolver), so the
priority (80, above avoid) only orders the status table. It is not required and not in the
default set: ``brooks start limiter``, or ``behaviours = ["limiter", ...]`` in a scenario.
"""

from __future__ import annotations

import math

import numpy as np

from brooks.behaviour import Behaviour, Observation, Wish


class Limiter(Behaviour):
    """States CLEAR (no opinion) / SLOW / STOP; sets ``max_vel`` only; priority 80."""

    name = "limiter"
    priority = 80

    def __init__(
        self,
        stop_distance: float = 0.25,  # m from the body: max_vel 0 closer than this
        slow_distance: float = 1.0,  # m from the body: no limit beyond this
        slow_speed: float = 0.2,  # m/s allowed at the slow distance (0 at the stop distance)
        width_ratio: float = 1.0,  # box half-width, in body radii
        **base,
    ):
        super().__init__(**base)
        self.stop_distance = float(stop_distance)
        self.slow_distance = float(slow_distance)
        self.slow_speed = float(slow_speed)
        self.width_ratio = float(width_ratio)
        if not 0.0 <= self.stop_distance < self.slow_distance:
            raise ValueError("need 0 <= stop_distance < slow_distance")
        if self.slow_speed < 0.0 or self.width_ratio <= 0.0:
            raise ValueError("slow_speed must be >= 0 and width_ratio > 0")

    def front_distance(self, obs: Observation) -> float:
        """m from the body to the closest echo in the box ahead (inf: none)."""
        ex, ey = obs.echo_points()
        clear = obs.clearances(self.radius)
        half = self.width_ratio * self.radius
        box = (ex >= 0.0) & (np.abs(ey) <= half) & (clear <= self.slow_distance)
        return float(clear[box].min()) if box.any() else math.inf

    def update(self, obs: Observation) -> Wish | None:
        """A ``max_vel`` limit (m/s) from the front distance; None beyond the slow distance."""
        d = self.front_distance(obs)
        if d < self.stop_distance:
            self.state = "STOP"
            return Wish(max_vel=0.0)
        if d > self.slow_distance:
            self.state = "CLEAR"
            return None
        self.state = "SLOW"
        frac = (d - self.stop_distance) / (self.slow_distance - self.stop_distance)
        return Wish(max_vel=self.slow_speed * frac)
