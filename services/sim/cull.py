"""Culled sonar maths: only the walls, map points and robots within a sonar's reach are tried.

The brute-force path (``sonar.cast_segments``, ``sonar.cone_pairs``, ``sonar.cast_circles``)
tries every obstacle. Here a uniform grid (``grid.py``) names the candidates first, and the same
per-pair arithmetic runs on them in "pair form", so every range, incidence and tie is the one of
the brute-force path: a wall or circle beyond ``max_range`` (plus the transducer's offset from the
robot centre) can give no echo, and ties between walls go to the lowest wall index, as ``argmin``
does. tests/unit/test_sim_grid.py compares both paths on random worlds.
"""

from __future__ import annotations

import math

import numpy as np
from brooks.services.sim.grid import DIAG, Buckets, CellLists, Grid

BAND = 1.0
"""m: map points whose grid cell starts within this of a transducer are cast first, to learn how
far each transducer can see; further cells are tried only when they start nearer than that."""

PAIRS = 400_000
"""Largest number of (ray, wall) pairs evaluated at once (bounds memory)."""


def cast_wall_pairs(
    o: np.ndarray, d: np.ndarray, per_robot: int, walls, lists: CellLists, centres: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """``sonar.cast_segments`` for rays (``per_robot`` per robot, robots at ``centres`` (N, 2)),
    trying only each robot's candidate walls from ``lists``. Returns (range m, cos incidence)."""
    best_t = np.full(len(o), np.inf)
    best_c = np.ones(len(o))
    rob, seg = lists.pairs(centres)
    if len(seg) == 0:
        return best_t, best_c
    # Chunks of whole robots (a robot's rays are its own), each at most PAIRS pairs.
    ends = np.cumsum(np.bincount(rob, minlength=len(centres)))
    k = np.arange(per_robot)
    lo = 0
    while lo < len(seg):
        last = np.searchsorted(ends, lo + max(1, PAIRS // per_robot), "right") - 1
        hi = int(ends[last]) if last >= 0 else 0
        hi = hi if hi > lo else int(ends[np.searchsorted(ends, lo, "right")])
        ray = (rob[lo:hi, None] * per_robot + k[None, :]).ravel()
        _walls_hit(o, d, ray, np.repeat(seg[lo:hi], per_robot), walls, best_t, best_c)
        lo = hi
    return best_t, best_c


def _walls_hit(o, d, ray, s, walls, best_t, best_c) -> None:
    """Fold pairs (ray, wall) into the per-ray nearest hit; ties go to the lowest wall index."""
    ox, oy, dx, dy = o[ray, 0], o[ray, 1], d[ray, 0], d[ray, 1]
    ex, ey = walls.ex[s], walls.ey[s]
    denom = dx * ey
    denom -= dy * ex
    wx, wy = walls.px[s] - ox, walls.py[s] - oy
    with np.errstate(divide="ignore", invalid="ignore"):
        t = wx * ey
        t -= wy * ex
        t /= denom
        u = wx * dy
        u -= wy * dx
        u /= denom
    ok = np.abs(denom) > 1e-12
    ok &= t > 0.0
    ok &= u >= 0.0
    ok &= u <= 1.0
    ray, s, t, denom = ray[ok], s[ok], t[ok], denom[ok]
    np.minimum.at(best_t, ray, t)
    win = t == best_t[ray]
    wr, ws, wd = ray[win], s[win], denom[win]
    lowest = np.full(len(best_t), np.iinfo(np.int64).max)
    np.minimum.at(lowest, wr, ws)
    pick = ws == lowest[wr]
    best_c[wr[pick]] = np.abs(wd[pick]) / walls.length[ws[pick]]


def beam_circle_pairs(
    origins: np.ndarray,
    axes: np.ndarray,
    half: float,
    per_robot: int,
    centres: np.ndarray,
    ring: float,
    items: Buckets,
    radius: float,
    reach: float,
    owner: np.ndarray | None = None,
    seen: tuple | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """``sonar.cone_pairs`` for circles of one ``radius`` at ``items.xy``, through the grid.

    Transducers ``origins`` (G, 2) at ``axes`` (G,) belong ``per_robot`` each to robots at
    ``centres`` (N, 2), none further than ``ring`` m from its robot's centre; ``owner`` (M,) names
    each item's robot (-1 or None: no robot). Returns the (transducer, item) pairs sorted by
    transducer then item: the pairs the brute-force test keeps, less (when ``seen`` = (ray
    origins, directions, rays per transducer, each ray's nearest hit so far) is given) those
    hidden behind a nearer hit, which can be neither a ray's nearest echo nor a tie with it;
    and with ``seen``, each ray's nearest hit among walls and the nearest points (else None).
    """
    grid = items.grid
    rob, cells = items.near(centres, reach + radius + ring)
    none = np.zeros(0, dtype=np.int64)
    if len(cells) == 0:
        return none, none, None
    g = (rob[:, None] * per_robot + np.arange(per_robot)[None, :]).ravel()
    cells = np.repeat(cells, per_robot)
    # Level 1: the cell's bounding circle must overlap the beam (or hold the transducer).
    big = DIAG * grid.cell + radius
    ci, cj = np.divmod(cells, grid.ny)
    cx = grid.x0 + (ci + 0.5) * grid.cell
    cy = grid.y0 + (cj + 0.5) * grid.cell
    keep, gap = _in_beam(origins[g], axes[g], half, cx, cy, big, reach, inside_ok=True)
    g, cells, gap = g[keep], cells[keep], gap[keep]  # gap: no item of the cell is nearer, m
    cxy = np.stack([cx[keep], cy[keep]], axis=1)
    if seen is None:
        return *_members(
            origins, axes, half, per_robot, items, radius, reach, owner, g, cells
        ), None
    # Level 2 in two passes: the cells within BAND m first, to learn how far each transducer
    # can see at most; then only the further cells that start nearer than that.
    o, d, offsets, best = seen
    k = len(offsets)
    near = gap <= BAND
    args = (origins, axes, half, per_robot, items, radius, reach, owner)
    gn, pn = _members(*args, g[near], cells[near])
    xy = items.xy
    rad = np.full(len(xy), radius)
    ray, pr = ray_pairs(origins, axes, offsets, gn, pn, xy, rad)
    from brooks.services.sim.sonar import cast_circles

    t_a = cast_circles(o, d, ray, pr, xy, rad)[0]
    limit = np.minimum(best, t_a)  # per ray: no echo can come from further, m
    sees = limit.reshape(-1, k).max(axis=1)  # per transducer, m
    far = np.nonzero(~near & (gap <= sees[g]))[0]
    # A further cell is needed only if one of its transducer's rays can pass through its
    # bounding circle and has met nothing nearer than the cell's near side.
    rf, cf = ray_pairs(origins, axes, offsets, g[far], far, cxy, np.full(len(g), big))
    hit = np.zeros(len(g), dtype=bool)
    hit[cf[gap[cf] <= limit[rf]]] = True
    far = far[hit[far]]
    gf, pf = _members(*args, g[far], cells[far])
    g, item = np.concatenate([gn, gf]), np.concatenate([pn, pf])
    v = items.xy[item] - origins[g]
    keep = np.sqrt(v[:, 0] * v[:, 0] + v[:, 1] * v[:, 1]) - radius <= sees[g]
    g, item = g[keep], item[keep]
    order = np.lexsort((item, g))
    return g[order], item[order], limit


def ray_pairs(origins, axes, offsets, g, c, centres, rad) -> tuple[np.ndarray, np.ndarray]:
    """The (ray, circle) pairs of (transducer, circle) pairs ``g``, ``c`` whose ray can meet the
    circle: its direction within asin(r / distance) of the circle's centre (plus 1e-7 rad for
    rounding), in the order of the brute-force expansion (transducer, circle, ray). A circle
    holding the transducer keeps every ray (``cast_circles`` then ignores it)."""
    k = len(offsets)
    v = centres[c] - origins[g]
    ux, uy = np.cos(axes[g]), np.sin(axes[g])
    a = np.arctan2(ux * v[:, 1] - uy * v[:, 0], ux * v[:, 0] + uy * v[:, 1])  # from the axis
    dist = np.sqrt(v[:, 0] * v[:, 0] + v[:, 1] * v[:, 1])
    r = rad[c]
    with np.errstate(invalid="ignore", divide="ignore"):
        bound = np.where(dist > r, np.arcsin(np.minimum(r / dist, 1.0)), np.pi)
    ok = np.abs(a[:, None] - offsets[None, :]) <= bound[:, None] + 1e-7
    ray = (g[:, None] * k + np.arange(k)[None, :])[ok]
    return ray, np.broadcast_to(c[:, None], ok.shape)[ok]


def _members(origins, axes, half, per_robot, items, radius, reach, owner, g, cells):
    """(transducer, item) pairs of the items in (transducer, cell) pairs that pass the
    brute-force beam test, sorted by transducer then item."""
    which, item = items.members(cells)
    g = g[which]
    xy = items.xy[item]
    keep = _in_beam(origins[g], axes[g], half, xy[:, 0], xy[:, 1], radius, reach)[0]
    if owner is not None:
        keep &= owner[item] != g // per_robot
    g, item = g[keep], item[keep]
    order = np.lexsort((item, g))
    return g[order], item[order]


def _in_beam(o, axes, half, cx, cy, r, reach, inside_ok: bool = False):
    """The cone_pairs test per pair: circle (cx, cy, r) within ``reach`` of transducer ``o`` and
    overlapping its beam, with the brute-force path's arithmetic. ``inside_ok`` also keeps a
    circle that holds the transducer (for cells, which stand for the circles inside them).
    Returns (kept, distance from the transducer to the circle's near side, m)."""
    ux, uy = np.cos(axes), np.sin(axes)
    ch, sh = math.cos(half), math.sin(half)
    vx = cx - o[:, 0]
    vy = cy - o[:, 1]
    d2 = vx * vx + vy * vy
    along = vx * ux + vy * uy
    r2 = r * r
    edge = ch * np.sqrt(np.maximum(d2 - r2, 0.0)) - sh * r
    ok = (d2 > r2) & (d2 <= (reach + r) ** 2) & (along >= edge - 1e-9)
    if inside_ok:
        ok |= d2 <= r2
    return ok, np.sqrt(d2) - r


def robot_buckets(centres: np.ndarray, cell: float) -> Buckets:
    """This tick's robot centres (N, 2) in a grid of ``cell`` m spanning them."""
    lo, hi = centres.min(axis=0), centres.max(axis=0)
    return Buckets(centres, Grid(lo, hi, cell))


class SonarIndex:
    """A world's walls and points indexed for sonars reaching ``reach`` m from a robot centre
    (max range plus the transducers' offset). Built once per world; robots are indexed per tick.

    ``walls`` is None when the map has at most ``FEW_WALLS`` walls; the sonar also tries all
    walls while robots x walls is at most that, which costs less than looking them up.
    ``points`` is None when the map has none.
    """

    FEW_WALLS = 128
    FEW_ROBOTS = 128
    """With at most this many robots all robot pairs are tried (no per-tick robot grid)."""
    WALL_SHARE = 0.5
    """Walls are culled only when a cell's list holds on average less than this share of them
    (in a 12 m box every robot can reach nearly every wall, and the lookup is overhead)."""

    def __init__(self, walls, points: np.ndarray, reach: float, cell: float = 0.5):
        self.reach = reach
        self.walls = None
        if len(walls):
            lo, hi = walls.seg.reshape(-1, 2).min(axis=0), walls.seg.reshape(-1, 2).max(axis=0)
            from brooks.services.sim.grid import wall_lists

            self.walls = wall_lists(walls, lo, hi, reach, cell=1.0)
            self.wall_share = float(self.walls.count.mean()) / len(walls)
        self.points = None
        if len(points):
            self.points = Buckets(points, Grid(points.min(axis=0), points.max(axis=0), cell))

    def cull_walls(self, robots: int) -> bool:
        """True when ``robots`` sonars should try only the walls near each robot."""
        if self.walls is None or robots * self.walls.n_items <= self.FEW_WALLS:
            return False
        return self.wall_share < self.WALL_SHARE
