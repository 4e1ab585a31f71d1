"""The static world: a map's wall segments and DATA points as geometry (numpy) and as pymunk shapes.

Walls are the map's LINES (zero-length lines are dropped); each DATA point becomes a small static
circle of ``point_radius`` m, so scanned clutter is something a robot can hit and a sonar can see.
The numpy arrays serve the sonar and clearance maths; the pymunk shapes serve collisions.
"""

from __future__ import annotations

import numpy as np
import pymunk

from brooks.mapfile import MapData

WALL = 1
"""pymunk collision type of every static obstacle (walls and points)."""

FEW_ITEMS = 64
"""Walls plus points up to which ``World.distance`` tries them all (a lookup costs more)."""

POINT_RADIUS = 0.025
"""m: radius of the static circle that stands for one DATA point."""


class Segments:
    """Segments (S, 4) m, with the per-segment constants that ray casts and distances reuse.

    Computed once per map rather than on every sonar sweep: at the control rate the set-up
    of a few small numpy arrays costs as much as the maths itself.
    """

    def __init__(self, seg):
        self.seg = np.asarray(seg, dtype=float).reshape(-1, 4)
        self.px, self.py = self.seg[:, 0].copy(), self.seg[:, 1].copy()
        self.ex, self.ey = self.seg[:, 2] - self.px, self.seg[:, 3] - self.py
        self.length = np.hypot(self.ex, self.ey)
        ee = self.ex * self.ex + self.ey * self.ey
        self.inv_ee = np.where(ee > 0, 1.0 / np.where(ee > 0, ee, 1.0), 0.0)  # 1/length^2

    def __len__(self) -> int:
        return len(self.seg)


def point_segment_distance(xy: np.ndarray, seg: Segments | np.ndarray) -> np.ndarray:
    """Distances (N, S) from points ``xy`` (N, 2) to segments ``seg`` (S, 4), m."""
    s = seg if isinstance(seg, Segments) else Segments(seg)
    px, py, ex, ey = s.px, s.py, s.ex, s.ey
    dx, dy = xy[:, 0:1] - px, xy[:, 1:2] - py
    u = np.clip((dx * ex + dy * ey) * s.inv_ee, 0.0, 1.0)
    cx, cy = dx - u * ex, dy - u * ey
    return np.sqrt(cx * cx + cy * cy)


def _pair_segment_distance(xy: np.ndarray, s: Segments, idx: np.ndarray) -> np.ndarray:
    """``point_segment_distance`` for pairs: point ``xy[i]`` (Q, 2) to wall ``idx[i]``, m."""
    px, py, ex, ey = s.px[idx], s.py[idx], s.ex[idx], s.ey[idx]
    dx, dy = xy[:, 0] - px, xy[:, 1] - py
    u = np.clip((dx * ex + dy * ey) * s.inv_ee[idx], 0.0, 1.0)
    cx, cy = dx - u * ex, dy - u * ey
    return np.sqrt(cx * cx + cy * cy)


def segments_cross(a: np.ndarray, b: np.ndarray, seg: np.ndarray) -> bool:
    """True when the segment a-b (two (2,) points) crosses or touches any of ``seg`` (S, 4)."""
    if len(seg) == 0:
        return False
    p, q = seg[:, 0:2], seg[:, 2:4]
    d = b - a
    e = q - p
    denom = d[0] * e[:, 1] - d[1] * e[:, 0]
    ap = p - a
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (ap[:, 0] * e[:, 1] - ap[:, 1] * e[:, 0]) / denom
        u = (ap[:, 0] * d[1] - ap[:, 1] * d[0]) / denom
    hit = (denom != 0) & (t >= 0) & (t <= 1) & (u >= 0) & (u <= 1)
    return bool(hit.any())


class World:
    """Static geometry of one map: ``segments`` (S, 4) m and ``points`` (P, 2) m."""

    def __init__(self, data: MapData, point_radius: float = POINT_RADIUS):
        self.name = data.name
        self.data = data
        seg = np.array(data.lines, dtype=float).reshape(-1, 4)
        length = np.hypot(seg[:, 2] - seg[:, 0], seg[:, 3] - seg[:, 1])
        self.segments = seg[length > 1e-6]
        self.walls = Segments(self.segments)
        self.points = np.array(data.points, dtype=float).reshape(-1, 2)
        self.point_radius = float(point_radius)
        (x0, y0), (x1, y1) = data.bounds()
        self.bounds = (x0, y0, x1, y1)
        self._nearest = None  # NearestIndex, built on the first distance query of a big map
        self._sonar: dict[float, object] = {}

    def sonar_index(self, reach: float):
        """The ``cull.SonarIndex`` of this world for sonars reaching ``reach`` m from a robot's
        centre, built once per reach."""
        from brooks.services.sim.cull import SonarIndex

        if reach not in self._sonar:
            self._sonar[reach] = SonarIndex(self.walls, self.points, reach)
        return self._sonar[reach]

    def add_to(self, space: pymunk.Space) -> None:
        """Add every wall and point as a static pymunk shape of collision type ``WALL``."""
        body = space.static_body
        shapes = []
        for x1, y1, x2, y2 in self.segments:
            shapes.append(pymunk.Segment(body, (x1, y1), (x2, y2), 0.0))
        for x, y in self.points:
            shapes.append(pymunk.Circle(body, self.point_radius, (x, y)))
        for s in shapes:
            s.collision_type = WALL
            s.friction = 0.0
            s.elasticity = 0.0
        space.add(*shapes)

    def distance(self, xy: np.ndarray) -> np.ndarray:
        """Distance (N,) from each point of ``xy`` (N, 2) to the nearest static obstacle, m.

        On a map of more than ``FEW_ITEMS`` walls and points a grid (``grid.NearestIndex``)
        names the few that can be nearest; the result is that of ``brute_distance``."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        s, p = len(self.segments), len(self.points)
        if s + p <= FEW_ITEMS:
            return self.brute_distance(xy)
        if self._nearest is None:
            from brooks.services.sim.grid import NearestIndex

            self._nearest = NearestIndex(self.walls, self.points, self.point_radius)
        near = self._nearest
        best = np.full(len(xy), np.inf)
        if near.walls is not None:
            q, w = near.walls.pairs(xy)
            np.minimum.at(best, q, _pair_segment_distance(xy[q], self.walls, w))
        if near.points is not None:
            q, pt = near.point_pairs(xy)
            d = xy[q] - self.points[pt]
            np.minimum.at(best, q, np.sqrt(np.einsum("pk,pk->p", d, d)) - self.point_radius)
        far = ~(best <= near.reach)  # nothing within reach: something further may be nearer
        if far.any():
            best[far] = self.brute_distance(xy[far])
        return best

    def brute_distance(self, xy: np.ndarray) -> np.ndarray:
        """``distance`` against every wall and point (the reference the grid must match), m."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        best = np.full(len(xy), np.inf)
        if len(self.segments):
            best = np.minimum(best, point_segment_distance(xy, self.walls).min(axis=1))
        if len(self.points):
            for i in range(0, len(xy), 64):  # chunked: maps can hold tens of thousands of points
                d = xy[i : i + 64, None, :] - self.points[None, :, :]
                dist = np.sqrt(np.einsum("npk,npk->np", d, d)).min(axis=1) - self.point_radius
                best[i : i + 64] = np.minimum(best[i : i + 64], dist)
        return best

    def flat_walls(self) -> list[float]:
        """Walls as ``[x1, y1, x2, y2, ...]`` m (for WorldInfo)."""
        return [float(v) for v in self.segments.ravel()]

    def flat_points(self) -> list[float]:
        """Map points as ``[x1, y1, x2, y2, ...]`` m (for WorldInfo)."""
        return [float(v) for v in self.points.ravel()]
