"""Start poses: the map's RobotHome for r0, free non-overlapping reachable poses for the rest."""

import itertools
import math

import numpy as np
import pytest
from brooks.services.sim.placement import GAP, place_robots
from brooks.services.sim.simulator import SimConfig, Simulator
from brooks.services.sim.world import World, segments_cross

from brooks.mapfile import MapData, load_map
from tests.conftest import corpus_map


def test_r0_starts_at_robot_home():
    s = Simulator(load_map("arena"))
    assert s.starts[0] == (1.5, 3.0, 0.0)


def test_triangle_home():
    s = Simulator(load_map(corpus_map("triangle.map")))
    x, y, th = s.starts[0]
    assert (x, y) == pytest.approx((5.09, 3.58)) and th == pytest.approx(math.radians(54))


def test_many_robots_do_not_overlap_walls_or_each_other():
    world = World(load_map("square"))
    poses = place_robots(world, (6.0, 3.35, 0.0), 60, 0.34)
    assert len(poses) == 60
    for (x1, y1, _), (x2, y2, _) in itertools.combinations(poses, 2):
        assert math.hypot(x1 - x2, y1 - y2) >= 2 * 0.34
    clear = world.distance([(x, y) for x, y, _ in poses]) - 0.34
    assert clear[1:].min() >= GAP - 1e-9


def test_robots_stay_in_r0s_region():
    # Two rooms split by a wall: nobody may be placed in the other room.
    rooms = MapData(
        "rooms", lines=[(0, 0, 6, 0), (6, 0, 6, 3), (6, 3, 0, 3), (0, 3, 0, 0), (3, 0, 3, 3)]
    )
    world = World(rooms)
    poses = place_robots(world, (1.5, 1.5, 0.0), 9, 0.25)  # a 3 x 3 lattice fits the room
    assert all(x < 3.0 for x, _, _ in poses)
    start = np.array(poses[0][:2])
    assert not any(segments_cross(start, np.array(p[:2]), world.segments) for p in poses[1:])
    with pytest.raises(ValueError, match="fit"):
        place_robots(world, (1.5, 1.5, 0.0), 10, 0.25)


def test_simulator_places_n_robots_with_names():
    s = Simulator(load_map("octagon"), SimConfig(robots=5))
    assert s.names == ["r0", "r1", "r2", "r3", "r4"]
    assert all(t > 0.0 for t in s.clearance())
