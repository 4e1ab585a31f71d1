"""Uniform-grid indexes, so that sensing and clearance cost grows with what a robot can reach.

``Buckets`` puts points (map points, or this tick's robot centres) into square cells (CSR
layout). ``CellLists`` keeps, per cell, the items a query anywhere in the cell may need: the
walls within a sonar's reach (``wall_lists``), or the walls and points that can be nearest to it
(``NearestIndex``). Every index is a superset filter: the exact maths then runs on the
candidates only, with the same arithmetic as the brute-force path, so results are unchanged
(tests/unit/test_sim_grid.py checks them against brute force on random worlds).
"""

from __future__ import annotations

import math

import numpy as np

DIAG = math.sqrt(2.0) / 2.0
"""Half the diagonal of a unit cell."""


def expand(starts: np.ndarray, counts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For ranges ``[starts[i], starts[i] + counts[i])``: (range index, position) of each member."""
    counts = np.asarray(counts, dtype=np.int64)
    total = int(counts.sum())
    which = np.repeat(np.arange(len(counts)), counts)
    first = np.cumsum(counts) - counts
    pos = np.repeat(np.asarray(starts, dtype=np.int64) - first, counts) + np.arange(total)
    return which, pos


class Grid:
    """Square cells of ``cell`` m covering [x0, x0 + nx cell) x [y0, y0 + ny cell)."""

    def __init__(self, lo: tuple[float, float], hi: tuple[float, float], cell: float):
        self.cell = float(cell)
        self.x0, self.y0 = float(lo[0]) - self.cell, float(lo[1]) - self.cell
        self.nx = max(1, int(math.ceil((hi[0] - self.x0) / self.cell)) + 1)
        self.ny = max(1, int(math.ceil((hi[1] - self.y0) / self.cell)) + 1)

    def cells(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(i, j) integer cell coordinates of ``xy`` (N, 2); may lie outside the grid."""
        i = np.floor((xy[:, 0] - self.x0) / self.cell).astype(np.int64)
        j = np.floor((xy[:, 1] - self.y0) / self.cell).astype(np.int64)
        return i, j

    def inside(self, i: np.ndarray, j: np.ndarray) -> np.ndarray:
        """True where (i, j) is a cell of the grid."""
        return (i >= 0) & (i < self.nx) & (j >= 0) & (j < self.ny)

    def centres(self) -> np.ndarray:
        """Centre of every cell, (nx * ny, 2) m, in cell-id order (id = i * ny + j)."""
        i, j = np.divmod(np.arange(self.nx * self.ny), self.ny)
        return np.stack([self.x0 + (i + 0.5) * self.cell, self.y0 + (j + 0.5) * self.cell], axis=1)

    def stencil(self, reach: float) -> np.ndarray:
        """Cell offsets (M, 2) whose cells come within ``reach`` m of some point of cell (0, 0)."""
        k = int(math.ceil(reach / self.cell)) + 1
        di, dj = np.meshgrid(np.arange(-k, k + 1), np.arange(-k, k + 1), indexing="ij")
        gx = np.maximum(np.abs(di) - 1, 0) * self.cell
        gy = np.maximum(np.abs(dj) - 1, 0) * self.cell
        keep = gx * gx + gy * gy <= reach * reach
        return np.stack([di[keep], dj[keep]], axis=1)


class Buckets:
    """Points ``xy`` (M, 2) m bucketed in ``grid``'s cells (every point must lie inside it):
    ``order`` lists point indices cell by cell, ``start``/``count`` per cell id."""

    def __init__(self, xy: np.ndarray, grid: Grid):
        self.grid = grid
        self.xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        i, j = grid.cells(self.xy)
        cid = i * grid.ny + j
        self.order = np.argsort(cid, kind="stable")
        self.count = np.bincount(cid, minlength=grid.nx * grid.ny)
        self.start = np.cumsum(self.count) - self.count

    def near(self, xy: np.ndarray, reach: float) -> tuple[np.ndarray, np.ndarray]:
        """(query, cell id) pairs: every non-empty cell that could hold a point within ``reach``
        m of each query point ``xy`` (Q, 2); a query outside the grid gets every non-empty cell."""
        g = self.grid
        st = g.stencil(reach)
        i, j = g.cells(xy)
        home = g.inside(i, j)
        ci = i[:, None] + st[None, :, 0]
        cj = j[:, None] + st[None, :, 1]
        ok = g.inside(ci, cj) & home[:, None]
        cid = np.where(ok, ci * g.ny + cj, 0)
        ok &= self.count[cid] > 0
        q, m = np.nonzero(ok)
        cells = cid[q, m]
        far = np.nonzero(~home)[0]
        if len(far):
            full = np.nonzero(self.count)[0]
            q = np.concatenate([q, np.repeat(far, len(full))])
            cells = np.concatenate([cells, np.tile(full, len(far))])
        return q, cells

    def members(self, cells: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(index into ``cells``, point index) for every point of each cell id in ``cells``."""
        which, pos = expand(self.start[cells], self.count[cells])
        return which, self.order[pos]


class CellLists:
    """Per cell of ``grid``, a list of item indices (CSR: ``items``, ``start``, ``count``)."""

    def __init__(self, grid: Grid, cell: np.ndarray, item: np.ndarray, n_items: int):
        self.grid = grid
        self.n_items = n_items
        order = np.lexsort((item, cell))
        self.items = item[order]
        self.count = np.bincount(cell, minlength=grid.nx * grid.ny)
        self.start = np.cumsum(self.count) - self.count

    def pairs(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(query, item) candidate pairs for query points ``xy`` (Q, 2): the lists of their cells
        (queries outside the grid get every item), sorted by query then item."""
        g = self.grid
        i, j = g.cells(xy)
        ok = g.inside(i, j)
        cid = np.where(ok, i * g.ny + j, 0)
        counts = np.where(ok, self.count[cid], self.n_items)
        which, pos = expand(np.where(ok, self.start[cid], 0), counts)
        inside = ok[which]
        items = np.where(inside, self.items[np.where(inside, pos, 0)], pos)
        return which, items


def wall_lists(segments, lo, hi, reach: float, cell: float = 1.0) -> CellLists:
    """Per cell, the walls (``Segments``) within ``reach`` m of some point of the cell: a sonar
    whose every echo lies within ``reach`` of the robot centre needs no other wall."""
    from brooks.services.sim.world import point_segment_distance

    g = Grid(lo, hi, cell)
    c = g.centres()
    cells, items = [], []
    for a in range(0, len(c), 256):
        d = point_segment_distance(c[a : a + 256], segments)
        ci, si = np.nonzero(d <= reach + DIAG * g.cell + 1e-9)
        cells.append(ci + a)
        items.append(si)
    return CellLists(g, np.concatenate(cells), np.concatenate(items), len(segments))


class NearestIndex:
    """The walls and points within ``reach`` m of a query, looked up in grids built once.

    ``World.distance`` takes the nearest of these candidates; when it lies within ``reach`` no
    other obstacle can be nearer, otherwise (open space) it falls back to trying them all.
    """

    def __init__(self, segments, points: np.ndarray, point_radius: float, reach: float = 2.0):
        self.reach = float(reach)
        self.point_radius = float(point_radius)
        self.walls = None
        if len(segments):
            xy = segments.seg.reshape(-1, 2)
            self.walls = wall_lists(segments, xy.min(axis=0), xy.max(axis=0), self.reach)
        self.points = None
        if len(points):
            self.points = Buckets(points, Grid(points.min(axis=0), points.max(axis=0), 0.5))

    def point_pairs(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(query, point) pairs: every point whose circle may lie within ``reach`` of a query."""
        q, cells = self.points.near(xy, self.reach + self.point_radius)
        which, item = self.points.members(cells)
        return q[which], item
