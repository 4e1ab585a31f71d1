"""The mapper on the real building maps (../shared/maps): line quality per map, and a robot
standing still adds no points.

In-process lock-step (simulator, the default behaviours avoid, follow and wander, the resolver
and ``Mapper`` fed every tick's odometry and sonar, seed 1, cone sonar): the same mapper and, as
measured on ActivMediaLab.map, the same map to the last digit as ``brooks run``'s whole stack,
at a fraction of the cost. The full 6,000-tick whole-stack figures are bench/bench_realmaps.py's
(docs/mapper.md, "Real buildings"); here each map runs ``TICKS`` ticks.
"""

from __future__ import annotations

import math

import pytest
from brooks.services.arbiter.resolver import resolve
from brooks.services.mapper.core import Mapper, MapperOptions
from brooks.services.sim.simulator import SimConfig, Simulator
from conftest import corpus_map

from brooks.behaviour import Observation
from brooks.launch.inprocess import make_behaviours
from brooks.mapfile import load_map
from brooks.mapmetrics import map_metrics
from brooks.messages import Command, MapPoints

TICKS = 1500
"""Ticks per map here (150 s of robot time)."""

# map: (false share at most, coverage of the seen walls at least) after TICKS ticks. Measured
# (docs/mapper.md, "Real buildings") with the lines snapped to the map's main directions
# (rectify.py): false 0.191, 0.168, 0.183 and seen coverage 0.578, 0.811, 0.685 for
# ActivMediaLab, office, triangle; without the snap (support check only) false 0.415, 0.382,
# 0.467, so a lost snap fails every map; before the support check 0.745, 0.557, 0.655.
BOUNDS = {
    "ActivMediaLab.map": (0.3, 0.45),
    "office.map": (0.3, 0.45),
    "triangle.map": (0.3, 0.45),
}


def run_map(path, ticks: int, seed: int = 1) -> dict:
    """The stack in one process for ``ticks`` ticks; the final map's metrics."""
    sim = Simulator(load_map(str(path)), SimConfig(seed=seed), epoch=1)
    behaviours = make_behaviours(seed=seed)
    info, world = sim.robot_info("r0"), sim.world_info()
    for b in behaviours:
        b.setup(info)
        b.initialise()
    mapper = Mapper(info, MapperOptions(), world)
    for _ in range(ticks + 1):
        odom, sonar = sim.odom("r0"), sim.sonar("r0")
        mapper.on_odom(odom)
        mapper.on_sonar(sonar)
        obs = Observation.from_messages(info, odom, sonar)
        desires = []
        for b in behaviours:
            wish = b.update(obs)
            if wish is not None:
                desires.append(wish.to_desire("r0", b.name, obs.tick, obs.t, b.priority, b.state))
        sim.step([resolve(desires).command("r0", obs.tick, obs.t)])
    snap = mapper.snapshot()
    return map_metrics(snap.xy, snap.lines, world.walls)


@pytest.mark.timeout(1200)  # 10 to 20 s a map on a quiet machine; > 300 s was seen at load 77
@pytest.mark.parametrize("name", sorted(BOUNDS))
def test_real_map_lines_are_walls(name):
    """Few false lines, and the walls the robot saw are mostly covered by lines."""
    m = run_map(corpus_map(name), TICKS)
    print(name, {k: round(v, 3) for k, v in m.items()})
    false_max, seen_min = BOUNDS[name]
    assert m["map_line_false_frac"] <= false_max
    assert m["map_line_coverage_seen"] >= seen_min
    assert (
        m["map_point_err_median_m"] < 0.1
    )  # 0.021 to 0.065 m: points on walls, not off by a robot radius


def test_standing_still_adds_no_points():
    """Drive, then stand still for 300 ticks: the map gains no point and the grid no evidence
    while the robot stands (the sonar's 0.01 m noise made each sweep new points before)."""
    sim = Simulator(load_map(str(corpus_map("triangle.map"))), SimConfig(seed=1), epoch=1)
    info, world = sim.robot_info("r0"), sim.world_info()
    mapper = Mapper(info, MapperOptions(), world)
    counts, stood = [], None
    for k in range(400):
        odom, sonar = sim.odom("r0"), sim.sonar("r0")
        out = mapper.on_odom(odom) + mapper.on_sonar(sonar)
        counts.append(sum(len(m.xy) // 2 for m in out if isinstance(m, MapPoints)))
        vel = 0.3 if k < 60 else 0.0  # 6 s forward, then stop
        if k == 100:
            stood = sim.truth("r0")
        sim.step([Command("r0", odom.tick, odom.t, vel, rot_vel=0.0)])
    end = sim.truth("r0")
    assert math.hypot(end.x - stood.x, end.y - stood.y) < 1e-3  # it did stand still
    assert sum(counts[:60]) > 50  # it did map while driving
    assert sum(counts[100:]) == 0, counts[100:]  # nothing once the robot has stood for 4 s
    assert mapper.still >= 150  # the still sweeps (every other one is used) were skipped
