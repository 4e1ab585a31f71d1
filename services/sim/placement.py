"""Start poses: r0 where asked, further robots at the nearest free poses reachable from it.

A breadth-first search over a square lattice of spacing ``2 * radius + GAP`` centred on r0's
start visits poses in order of lattice distance; a lattice point is usable when the body would be
at least ``GAP`` from every wall and point and the straight move from its parent crosses no wall,
so every robot starts in the same free region as r0 and no two bodies overlap. All robots face
r0's heading.
"""

from __future__ import annotations

from collections import deque

import numpy as np
from brooks.services.sim.world import World, segments_cross

GAP = 0.2
"""m: free space kept between a placed body and walls or other bodies."""

MAX_VISITS = 200_000


def place_robots(
    world: World, start: tuple[float, float, float], count: int, radius: float
) -> list[tuple[float, float, float]]:
    """``count`` start poses: ``start`` first, then nearby free ones; ValueError if too many."""
    x0, y0, th = (float(v) for v in start)
    poses = [(x0, y0, th)]
    if count == 1:
        return poses
    step = 2.0 * radius + GAP
    bx0, by0, bx1, by1 = world.bounds
    origin = np.array([x0, y0])
    seen = {(0, 0)}
    queue = deque([(0, 0)])
    visits = 0
    while queue and len(poses) < count and visits < MAX_VISITS:
        i, j = queue.popleft()
        visits += 1
        here = origin + step * np.array([i, j])
        for di, dj in ((1, 0), (0, 1), (-1, 0), (0, -1), (1, 1), (-1, 1), (-1, -1), (1, -1)):
            cell = (i + di, j + dj)
            if cell in seen:
                continue
            seen.add(cell)
            p = origin + step * np.array(cell)
            if not (bx0 <= p[0] <= bx1 and by0 <= p[1] <= by1):
                continue
            if world.distance(p[None, :])[0] < radius + GAP:
                continue
            if segments_cross(here, p, world.segments):
                continue
            poses.append((float(p[0]), float(p[1]), th))
            queue.append(cell)
            if len(poses) == count:
                break
    if len(poses) < count:
        raise ValueError(
            f"only {len(poses)} of {count} robots fit in the free space around ({x0:.2f}, {y0:.2f})"
        )
    return poses
