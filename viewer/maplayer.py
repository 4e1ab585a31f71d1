"""The scene's map layer: a robot's learned points and wall lines, drawn so the true walls stay
readable under them at any map size.

Points are thinned to one per ``cell`` (1 cm, or a 2000th of the world's extent on big maps):
at the framed view a 1 cm cell is about one screen pixel, so a point in a cell already drawn
adds nothing visible, and what the browser draws is bounded by the mapped area, not by how many
sweeps saw it (the wall band of the 8 x 6 m arena holds about 26,000 such cells). They go out in
append-only chunks at most every ``CHUNK_PERIOD`` s, with float16 coordinates relative to each
chunk's centre; past ``MAX_CHUNKS`` chunks the drawn points are merged into one node (one draw
call). Size and tint follow the drawn points' density ``d`` per m² of the map's extent (see
``point_style``). Learned lines are amber, 2 px, under the true walls (blue, 3 px, on top).
"""

from __future__ import annotations

import math
import time

import numpy as np
import viser

POINTS = (200, 0, 200)
"""Map point colour at low density (magenta); denser maps tint it towards white."""
LINES = (230, 160, 0)
"""Learned wall lines (amber): not the true walls' blue."""
LINE_PX = 2.0
"""Learned line width, screen px."""
POINTS_Z, LINES_Z = 0.02, 0.03
"""m above the floor: points under lines, both under the true walls (scene.WALL_Z)."""
CELL = 0.01
"""m, the thinning grid's cell (about one screen pixel at the framed view of a 10 m world)."""
MAX_CELLS = 2000
"""Cells across the world's larger extent at most (a bigger world gets a bigger cell)."""
CHUNK_PERIOD = 0.5
"""s (wall) between point chunks of one robot (a mapper's batch every tick would be a node per
tick)."""
MAX_CHUNKS = 64
"""Chunks of one robot before they are merged into one node (re-sent once, about 6 B a point)."""
SIZE_MIN = 0.01
"""m, the smallest point drawn (one cell)."""
SPACING = 0.4
"""Point size as a share of the mean spacing 1 / sqrt(d) of the drawn points."""
DENSE = (100.0, 1000.0)
"""Points per m² at which the tint starts to pale and at which it is palest."""
PALEST = 0.5
"""Share of the point colour left at the palest tint (the rest is white): viser 1.1's point
clouds have no opacity, so a paler colour stands in for alpha."""


def point_style(drawn: int, area: float, size_max: float) -> tuple[float, tuple[int, int, int]]:
    """(point size m, colour) for ``drawn`` points over ``area`` m².

    The rule: ``d = drawn / area``; size = ``SPACING / sqrt(d)`` clipped to [SIZE_MIN,
    size_max] and rounded to 5 mm (so the size moves in steps, not every chunk); the tint keeps
    1.0 of POINTS below DENSE[0] points/m², PALEST of it from DENSE[1] up, log-linear between,
    rounded to 0.1. On the arena (48 m², size_max 0.03 m): 9,077 drawn points (the test's 10k
    map) give 0.03 m at tint 0.9; 26,000 give 0.015 m at 0.7; 65,845 (its 150k map) 0.01 m at 0.5.
    """
    d = max(drawn, 1) / max(area, 1e-6)
    size = min(max(SPACING / math.sqrt(d), SIZE_MIN), max(size_max, SIZE_MIN))
    size = max(SIZE_MIN, round(size / 0.005) * 0.005)
    lo, hi = (math.log10(v) for v in DENSE)
    f = min(max((math.log10(d) - lo) / (hi - lo), 0.0), 1.0)
    a = round(1.0 - (1.0 - PALEST) * f, 1)
    colour = tuple(int(round(a * c + (1 - a) * 255)) for c in POINTS)
    return size, colour


def cell_for(extent: float) -> float:
    """Thinning cell, m, for a world ``extent`` m across (its larger side)."""
    return max(CELL, extent / MAX_CELLS)


class Thinner:
    """Keeps the first point of each ``cell`` x ``cell`` m square, over all batches."""

    def __init__(self, cell: float = CELL):
        self.cell = cell
        self.seen: set[int] = set()
        self.dropped = 0  # points that fell in a square already drawn

    def new(self, xy: np.ndarray) -> np.ndarray:
        """The rows of ``xy`` (N, 2) m whose squares hold no point yet (finite rows only)."""
        xy = xy[np.isfinite(xy).all(axis=1)]
        ij = np.clip(np.floor(xy / self.cell), -(2**30), 2**30).astype(np.int64)
        keys = ij[:, 0] * (2**32) + ij[:, 1]
        _, first = np.unique(keys, return_index=True)
        first.sort()
        seen, pairs = self.seen, zip(first.tolist(), keys[first].tolist(), strict=True)
        keep = [i for i, k in pairs if k not in seen]
        seen.update(keys[keep].tolist())
        self.dropped += len(xy) - len(keep)
        return xy[keep]


class RobotMap:
    """One robot's map nodes for one map epoch: point chunks under a frame, and its lines."""

    def __init__(self, scene: viser.SceneApi, robot: str, epoch: int, cell: float):
        self.scene, self.robot, self.epoch = scene, robot, epoch
        self.frame = scene.add_frame(f"/points/{robot}/e{epoch}", show_axes=False)
        self.thin = Thinner(cell)
        self.chunks: list = []  # point-cloud handles in this epoch
        self.parts: list[np.ndarray] = []  # drawn points (N, 2) float32, for a merge
        self.drawn = 0  # coordinates of the state's map taken so far
        self.n_drawn = 0  # points drawn (after thinning)
        self.waiting = np.zeros((0, 2), np.float32)  # thinned, not sent yet
        self.sent_at = -math.inf
        self.made = 0  # chunk names used
        self.bytes = 0  # point coordinates sent, bytes (a merge counts again)
        self.style = (0.0, POINTS)

    def take(self, points: list[float], n: int) -> None:
        """Thin the state's coordinates ``drawn:n`` into the waiting points."""
        if n > self.drawn:
            new = np.asarray(points[self.drawn : n], dtype=np.float32).reshape(-1, 2)
            self.drawn = n
            fresh = self.thin.new(new)
            if len(fresh):
                self.waiting = np.concatenate([self.waiting, fresh])

    def due(self, now: float) -> bool:
        """Whether waiting points should go out now (one chunk per CHUNK_PERIOD s)."""
        return len(self.waiting) > 0 and now - self.sent_at >= CHUNK_PERIOD

    def send(self, now: float, style: tuple[float, tuple]) -> int:
        """Send the waiting points as one chunk (merging all chunks past MAX_CHUNKS); returns
        the chunks sent (0 or 1)."""
        if not len(self.waiting):
            return 0
        self.parts.append(self.waiting)
        self.n_drawn += len(self.waiting)
        self.waiting = np.zeros((0, 2), np.float32)
        self.sent_at = now
        if len(self.chunks) >= MAX_CHUNKS:
            old, self.chunks = self.chunks, []
            self.parts = [np.concatenate(self.parts)]
            self._cloud(self.parts[0], style)
            for h in old:
                h.remove()
        else:
            self._cloud(self.parts[-1], style)
        return 1

    def restyle(self, style: tuple[float, tuple]) -> None:
        """Set every chunk's size and colour if the style moved (a few bytes per chunk, no
        points re-sent)."""
        if style != self.style:
            self.style = style
            for h in self.chunks:
                h.point_size, h.colors = style[0], np.asarray(style[1], np.uint8)

    def _cloud(self, xy: np.ndarray, style: tuple[float, tuple]) -> None:
        centre = (xy.min(axis=0) + xy.max(axis=0)) / 2  # float16 offsets stay within a few m
        rel = np.concatenate([xy - centre, np.zeros((len(xy), 1), np.float32)], axis=1)
        rel = rel.astype(np.float16)
        self.bytes += rel.nbytes
        self.chunks.append(
            self.scene.add_point_cloud(
                f"/points/{self.robot}/e{self.epoch}/c{self.made}",
                rel,
                style[1],
                point_size=style[0],
                point_shape="circle",
                point_shading="flat",
                position=(float(centre[0]), float(centre[1]), POINTS_Z),
            )
        )
        self.made += 1

    def remove(self) -> None:
        """Drop this epoch's chunks (their frame takes them with it)."""
        self.frame.remove()


def segments(flat: list[float], z: float = 0.0) -> np.ndarray:
    """Flat ``[x1, y1, x2, y2, ...]`` to viser's (N, 2, 3) segment array."""
    a = np.asarray(flat, dtype=np.float32).reshape(-1, 2, 2)
    return np.concatenate([a, np.full((len(a), 2, 1), z, np.float32)], axis=2)


class MapLayer:
    """Every robot's map: points (thinned, chunked, styled by density) and learned lines."""

    def __init__(self, scene: viser.SceneApi, size_max: float = 0.03):
        self.scene = scene
        self.size_max = size_max
        self.area = 0.0  # m², the world's extent (0 until known: the points' own then)
        self.cell = CELL
        self.maps: dict[str, RobotMap] = {}
        self.lines: dict[str, tuple] = {}  # robot -> (key, handle)
        self.chunks_sent = 0
        self.bytes_sent = 0  # point coordinates sent over all robots and epochs, bytes

    def set_world(self, walls: list[float]) -> None:
        """Take the world's extent (m) for the density rule and the thinning cell."""
        if walls:
            a = np.asarray(walls, dtype=np.float64).reshape(-1, 2)
            w, h = a.max(axis=0) - a.min(axis=0)
            self.area = float(max(w, 1.0) * max(h, 1.0))
            self.cell = cell_for(float(max(w, h)))

    def drawn(self) -> int:
        """Points drawn over all robots."""
        return sum(m.n_drawn for m in self.maps.values())

    def update(self, robot: str, r, now: float | None = None) -> None:
        """Bring one robot's map nodes up to date with its RobotState ``r``."""
        now = time.monotonic() if now is None else now
        m = self.maps.get(robot)
        if m is None or m.epoch != r.map_epoch:
            if m is not None:
                m.remove()
            m = self.maps[robot] = RobotMap(self.scene, robot, r.map_epoch, self.cell)
        m.take(r.points, r.n_points)
        if m.due(now):
            style = self._style(m.n_drawn + len(m.waiting))
            before = m.bytes
            self.chunks_sent += m.send(now, style)
            self.bytes_sent += m.bytes - before
            m.restyle(style)
        self._lines(robot, r.lines)

    def _style(self, n: int) -> tuple[float, tuple]:
        area = self.area
        if area <= 0.0:  # no world yet: the drawn points' own bounding box
            parts = [p for m in self.maps.values() for p in m.parts + [m.waiting] if len(p)]
            if parts:
                a = np.concatenate(parts)
                w, h = a.max(axis=0) - a.min(axis=0)
                area = float(max(w, 1.0) * max(h, 1.0))
            else:
                area = 1.0
        return point_style(n, area, self.size_max)

    def _lines(self, robot: str, lines: list[float]) -> None:
        key = (len(lines), tuple(lines[-4:]))
        old_key, handle = self.lines.get(robot, (None, None))
        if key == old_key:
            return
        if lines:
            seg = segments(lines, LINES_Z)
            if handle is None:
                handle = self.scene.add_line_segments(
                    f"/lines/{robot}", seg, LINES, thickness=LINE_PX, thickness_units="screen"
                )
            else:
                handle.points = seg
        elif handle is not None:
            handle.remove()
            handle = None
        self.lines[robot] = (key, handle)

    def remove(self, robot: str) -> None:
        """Take a robot's map and lines out of the scene."""
        m = self.maps.pop(robot, None)
        if m is not None:
            m.remove()
        _, handle = self.lines.pop(robot, (None, None))
        if handle is not None:
            handle.remove()
