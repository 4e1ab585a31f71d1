"""What the mapper believes: the world's extent and how far a wheel can roll in a tick.

Both come from the simulator's own descriptions (``WorldInfo``, ``RobotInfo``), so they hold for
any world and robot model. They turn "the mapper believes anything" into two checks:

- ``Extent``: the bounding box of the world's walls, points and the robot's start, grown by the
  sonar's maximum range. No echo can come from outside it, so map points and occupancy-grid cells
  beyond it are dropped (a wrong pose there is a fault, not a discovery).
- ``WheelLimit``: a wheel's travel between two odometry messages ``gap`` ticks apart is at most
  ``MARGIN * (max_vel + max_rot_vel * wheelbase / 2) * dt * gap + SLACK`` m. The wheel speed is
  the forward speed plus the turn's share, and the margin covers the simulator's odometry error
  and a push in a collision. An increment beyond that is not integrated.
"""

from __future__ import annotations

import math

import numpy as np

MARGIN = 2.0
"""Factor over the fastest commanded wheel speed that an odometry increment may reach."""

SLACK = 0.01
"""m added to every wheel limit: encoder quantisation (a tick is well under 1 mm)."""


class Extent:
    """An axis-aligned box, m: ``lo`` = (x, y) and ``hi`` = (x, y)."""

    def __init__(self, lo: tuple[float, float], hi: tuple[float, float]):
        self.lo, self.hi = (float(lo[0]), float(lo[1])), (float(hi[0]), float(hi[1]))

    @classmethod
    def of_world(cls, world, start: tuple[float, float], margin: float) -> Extent:
        """The world's walls, points and ``start`` (x, y), grown by ``margin`` m on every side.

        Non-finite coordinates are ignored; a world with nothing in it is ``start`` +- margin."""
        xs = [start[0], *world.walls[0::2], *world.points[0::2]]
        ys = [start[1], *world.walls[1::2], *world.points[1::2]]
        xs = [v for v in xs if math.isfinite(v)] or [0.0]
        ys = [v for v in ys if math.isfinite(v)] or [0.0]
        return cls((min(xs) - margin, min(ys) - margin), (max(xs) + margin, max(ys) + margin))

    @property
    def bounds(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """((min x, min y), (max x, max y)), m."""
        return self.lo, self.hi

    def contains(self, xy) -> np.ndarray:
        """A boolean mask (N,) of the points (N, 2) inside the box (NaN is outside)."""
        p = np.asarray(xy, dtype=float).reshape(-1, 2)
        return (
            (p[:, 0] >= self.lo[0])
            & (p[:, 0] <= self.hi[0])
            & (p[:, 1] >= self.lo[1])
            & (p[:, 1] <= self.hi[1])
        )

    def __contains__(self, xy) -> bool:
        return bool(self.contains(xy)[0])

    def __repr__(self) -> str:
        (x0, y0), (x1, y1) = self.lo, self.hi
        return f"[{x0:.2f}, {x1:.2f}] x [{y0:.2f}, {y1:.2f}] m"


class WheelLimit:
    """The largest plausible encoder increment per wheel for a tick gap (see the module doc)."""

    def __init__(self, info, dt: float, margin: float = MARGIN, slack: float = SLACK):
        if not (dt > 0 and math.isfinite(dt)):
            raise ValueError(f"dt must be positive and finite, not {dt}")
        speed = info.max_vel + info.max_rot_vel * info.wheelbase / 2.0  # m/s, fastest wheel
        self.per_tick = margin * speed * dt  # m
        self.slack = slack
        self.ticks_per_m = info.ticks_per_rev / (2.0 * math.pi * info.wheel_radius)

    def metres(self, gap: int) -> float:
        """m a wheel may roll over ``gap`` ticks."""
        return self.per_tick * max(gap, 1) + self.slack

    def plausible(self, d_left: int, d_right: int, gap: int) -> bool:
        """True when both encoder increments (ticks) fit ``gap`` ticks of driving."""
        most = self.metres(gap) * self.ticks_per_m
        return abs(d_left) <= most and abs(d_right) <= most
