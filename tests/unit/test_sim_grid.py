"""Spatial culling of the simulator (grid.py, cull.py): the culled sonar and clearance give
exactly the brute-force results, on random worlds and poses and at the edges."""

import math

import numpy as np
import pytest
from brooks.services.sim.grid import Buckets, Grid
from brooks.services.sim.simulator import SimConfig, Simulator
from brooks.services.sim.sonar import SonarModel, SonarParams
from brooks.services.sim.world import World

from brooks.mapfile import MapData
from brooks.robots import SONAR_RING, get_model

MODEL = get_model("peoplebot")


def world(lines=(), points=()) -> World:
    return World(MapData("w", lines=list(lines), points=list(points)))


def both(w: World, poses, params=None, ring=SONAR_RING, seed=3):
    """(culled, brute) ranges of robots at ``poses`` in ``w``, with the same noise draws."""
    params = params or SonarParams()
    sm = SonarModel(ring, params)
    poses = np.asarray(poses, dtype=float).reshape(-1, 3)
    radii = np.full(len(poses), MODEL.radius)
    index = w.sonar_index(params.max_range + sm.ring)
    index.FEW_ROBOTS = 16  # these small worlds take every culled path: the robot grid too,
    index.WALL_SHARE = 1.0  # and the wall lists however many walls a robot can reach
    args = (poses, radii, w.walls, w.points, w.point_radius)
    culled = sm.ranges(*args, np.random.default_rng(seed), index)
    brute = sm.ranges(*args, np.random.default_rng(seed), None)
    return culled, brute


def random_world(rng, walls: int, points: int, size: float = 20.0) -> World:
    a = rng.uniform(0, size, (walls, 2))
    b = a + rng.normal(0, 2.0, (walls, 2))
    lines = [tuple(v) for v in np.hstack([a, b])]
    # Points in clumps along short strokes, like a laser scan's, plus a few loose ones.
    base = rng.uniform(0, size, (max(1, points // 50), 2))
    pts = base[rng.integers(0, len(base), points)] + rng.normal(0, 0.3, (points, 2))
    return world(lines, [tuple(p) for p in pts])


@pytest.mark.parametrize("mode", ["cone", "ray"])
def test_culled_sonar_equals_brute_force_on_random_worlds(mode):
    rng = np.random.default_rng(20261221)
    params = SonarParams(mode=mode)
    for trial in range(12):
        w = random_world(rng, walls=int(rng.integers(65, 200)), points=int(rng.integers(0, 3000)))
        n = int(rng.integers(1, 70))
        poses = np.column_stack([rng.uniform(-2, 22, (n, 2)), rng.uniform(-math.pi, math.pi, n)])
        culled, brute = both(w, poses, params)
        assert np.array_equal(culled, brute), f"trial {trial}: {np.abs(culled - brute).max()}"
        assert (brute < params.max_range).mean() > 0.2  # the worlds are not empty to the sonar


def test_culled_clearance_equals_brute_force_on_random_worlds():
    rng = np.random.default_rng(7)
    for _ in range(10):
        w = random_world(rng, walls=int(rng.integers(0, 150)), points=int(rng.integers(0, 4000)))
        xy = rng.uniform(-5, 25, (300, 2))  # inside, at the edges and outside the map
        assert np.array_equal(w.distance(xy), w.brute_distance(xy))


def test_many_robots_see_each_other_through_the_robot_grid():
    # 60 robots (more than the 16 of ``both``: the per-tick robot grid is used) on a 1 m
    # lattice, in a box of 69 walls; r0's front transducers see r1 1 m ahead.
    box = [(x, -1.0, x + 0.2, -1.0) for x in np.arange(-1.0, 13.0, 0.2)][:66]
    box += [(-1.0, -1.0, -1.0, 7.0), (13.0, -1.0, 13.0, 7.0), (-1.0, 7.0, 13.0, 7.0)]
    w = world(box)
    poses = [(float(x), float(y), 0.0) for y in range(6) for x in range(10)]
    culled, brute = both(w, poses)
    assert w.sonar_index(5.0 + SonarModel(SONAR_RING, SonarParams()).ring).cull_walls(len(poses))
    assert np.array_equal(culled, brute)
    front = SONAR_RING[3][0]
    ahead = 1.0 - MODEL.radius - front  # r1 at x = 1, its near side 0.66 m from r0's centre
    assert culled[0, 3] == pytest.approx(ahead, abs=0.05)
    assert culled[0, 4] == pytest.approx(ahead, abs=0.05)


def test_robots_at_cell_boundaries():
    rng = np.random.default_rng(11)
    w = random_world(rng, walls=100, points=2000, size=12.0)
    index = w.sonar_index(5.0 + SonarModel(SONAR_RING, SonarParams()).ring)
    g = index.points.grid
    xs = g.x0 + g.cell * np.arange(4, 20, 3)  # exactly on cell edges of the point grid
    ys = g.y0 + g.cell * np.arange(4, 20, 3)
    poses = [(x, y, a) for x in xs for y in ys for a in (0.0, math.pi / 4)]
    culled, brute = both(w, poses)
    assert np.array_equal(culled, brute)
    wg = index.walls.grid
    on_wall_cells = [(wg.x0 + wg.cell * k, wg.y0 + wg.cell * k, 0.3) for k in range(2, 14)]
    culled, brute = both(w, on_wall_cells)
    assert np.array_equal(culled, brute)
    xy = np.array([p[:2] for p in poses + on_wall_cells])
    assert np.array_equal(w.distance(xy), w.brute_distance(xy))


def test_an_echo_at_exactly_max_range_is_kept_and_one_beyond_is_not():
    # One ray transducer at the robot centre looking along +x; walls at 5.0 m and beyond.
    ring = [(0.0, 0.0, 0.0)]
    params = SonarParams(mode="ray", ray_noise=0.0)
    filler = [(100.0 + i, 100.0, 100.5 + i, 100.0) for i in range(140)]  # > FEW_WALLS: cull
    assert world(filler).sonar_index(5.0).walls is not None
    at = world([(5.0, -1.0, 5.0, 1.0)] + filler)
    culled, brute = both(at, [(0.0, 0.0, 0.0)], params, ring)
    assert culled[0, 0] == brute[0, 0] == 5.0
    # Moved 1 mm beyond range with a nearer wall off the beam: no echo, max range, both ways.
    past = world([(5.001, -1.0, 5.001, 1.0), (2.0, 1.0, 2.0, 2.0)] + filler)
    culled, brute = both(past, [(0.0, 0.0, 0.0)], params, ring)
    assert culled[0, 0] == brute[0, 0] == 5.0
    # A point circle whose near side is exactly at 5 m.
    dot = world(filler, [(5.0 + 0.025, 0.0)])
    culled, brute = both(dot, [(0.0, 0.0, 0.0)], params, ring)
    assert culled[0, 0] == brute[0, 0] == pytest.approx(5.0)


def test_empty_world():
    w = world()
    for poses in ([(0.0, 0.0, 0.0)], [(3.0 * i, 0.0, 0.0) for i in range(40)]):
        culled, brute = both(w, poses)
        assert np.array_equal(culled, brute)
    assert np.all(both(w, [(0.0, 0.0, 0.0)])[0] == 5.0)
    assert np.isinf(w.distance(np.zeros((2, 2)))).all()
    s = Simulator(MapData("empty"), SimConfig(robots=1))
    s.step([])
    assert s.truth("r0").clearance == 1000.0


def test_buckets_name_every_point_within_reach():
    rng = np.random.default_rng(5)
    pts = rng.uniform(0, 10, (3000, 2))
    b = Buckets(pts, Grid(pts.min(axis=0), pts.max(axis=0), 0.5))
    q = np.array([[5.0, 5.0], [0.0, 0.0], [-30.0, 4.0], [5.25, 5.5]])
    qi, cells = b.near(q, 1.7)
    which, item = b.members(cells)
    for k in range(len(q)):
        found = set(item[qi[which] == k].tolist())
        within = set(np.nonzero(np.hypot(*(pts - q[k]).T) <= 1.7)[0].tolist())
        assert within <= found
        assert len(found) < len(pts) or k == 2  # outside the grid: every point
