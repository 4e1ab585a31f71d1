"""Sonar echoes to world points (the report's Figure 9) and the report's batching of them.

The report computes ``x_s = cos(theta_s) (D + R)``, ``y_s = sin(theta_s) (D + R)``: that assumes
every transducer sits on a circle of radius R facing outwards. The PeopleBot ring does not (its
transducers are 69-255 mm ahead of or behind the centre), so we use each transducer's own pose
``(sx, sy, hs)`` from RobotInfo instead: ``x_s = sx + cos(hs) D``, ``y_s = sy + sin(hs) D``;
then, as in the report, rotate by the robot heading and translate by its position.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

SECTOR = math.radians(30.0)
"""Echoes are visited sector by sector (30 degree sectors of transducer heading), as in the
report."""


def echo_points(pose, sonar_x, sonar_y, sonar_heading, ranges, max_range: float):
    """World points (N, 2) m and their transducer indices (N,) for every real echo.

    ``ranges`` are m from each transducer face; a reading ``>= max_range`` is no echo.
    """
    x, y, th = pose
    d = np.asarray(ranges, dtype=float)
    sx, sy, hs = (np.asarray(a, dtype=float) for a in (sonar_x, sonar_y, sonar_heading))
    idx = np.flatnonzero(d < max_range)
    xs = sx[idx] + np.cos(hs[idx]) * d[idx]
    ys = sy[idx] + np.sin(hs[idx]) * d[idx]
    c, s = math.cos(th), math.sin(th)
    world = np.column_stack((x + c * xs - s * ys, y + s * xs + c * ys))
    return world, idx


class PointBatcher:
    """Turns sonar sweeps into batches of ``batch`` points from distinct transducers.

    Every ``every``-th sweep is used; its echoes are queued sector by sector. A batch is the
    oldest queued points with distinct transducers. A point that has waited ``flush_after`` used
    sweeps leaves in a short batch rather than wait for ever (one wall seen by one transducer).
    """

    def __init__(
        self,
        sonar_x,
        sonar_y,
        sonar_heading,
        sonar_max_range: float,
        max_range: float = 5.0,
        batch: int = 5,
        every: int = 2,
        flush_after: int = 5,
    ):
        if batch < 1 or every < 1 or flush_after < 1:
            raise ValueError("batch, every and flush_after must be at least 1")
        self.sonar_x, self.sonar_y = list(sonar_x), list(sonar_y)
        self.sonar_heading = list(sonar_heading)
        self.max_range = min(max_range, sonar_max_range)
        self.batch, self.every, self.flush_after = batch, every, flush_after
        sector = [int(((h + math.pi) % (2 * math.pi)) // SECTOR) for h in self.sonar_heading]
        self._order = sorted(range(len(sector)), key=lambda i: (sector[i], i))
        self._rank = {i: r for r, i in enumerate(self._order)}
        self._queue: deque = deque()  # (sweep number, transducer, x, y)
        self.sweeps = 0  # sweeps seen
        self.used = 0  # sweeps used

    def add(self, pose, ranges) -> list[list[float]]:
        """Feed one sweep; return the finished batches, each a flat ``[x0, y0, ...]`` list."""
        self.sweeps += 1
        if (self.sweeps - 1) % self.every:
            return []
        world, idx = echo_points(
            pose, self.sonar_x, self.sonar_y, self.sonar_heading, ranges, self.max_range
        )
        return self.push(world, idx)

    def push(self, world, idx) -> list[list[float]]:
        """Queue one used sweep's points (N, 2) from transducers ``idx`` (N,); return the
        finished batches (``add`` without the decimation and the transform)."""
        self.used += 1
        for k in sorted(range(len(idx)), key=lambda k: self._rank.get(int(idx[k]), 0)):
            self._queue.append((self.used, int(idx[k]), float(world[k, 0]), float(world[k, 1])))
        out = []
        while True:
            full = self._take(partial=False)
            if full is None:
                break
            out.append(full)
        while self._queue and self.used - self._queue[0][0] >= self.flush_after:
            out.append(self._take(partial=True))
        return out

    def _take(self, partial: bool) -> list[float] | None:
        """Remove and return the oldest points from distinct transducers (None if too few)."""
        chosen, seen = [], set()
        for pos, (_, sensor, _, _) in enumerate(self._queue):
            if sensor not in seen:
                seen.add(sensor)
                chosen.append(pos)
                if len(chosen) == self.batch:
                    break
        if not chosen or (len(chosen) < self.batch and not partial):
            return None
        flat: list[float] = []
        for pos in reversed(chosen):
            _, _, x, y = self._queue[pos]
            del self._queue[pos]
            flat[:0] = [x, y]
        return flat

    @property
    def pending(self) -> int:
        """Points queued but not yet batched."""
        return len(self._queue)
