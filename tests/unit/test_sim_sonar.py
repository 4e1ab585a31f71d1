"""Sonar: range geometry, max range, specular dropouts, other robots, seeded repeatability."""

import math

import numpy as np
import pytest
from brooks.services.sim.simulator import SimConfig, Simulator
from brooks.services.sim.sonar import (
    SonarModel,
    SonarParams,
    cast_circles,
    cast_segments,
    cone_pairs,
)
from brooks.services.sim.world import Segments

from brooks.mapfile import MapData
from brooks.robots import SONAR_RING

BOX = MapData("box", lines=[(1, -5, 1, 5), (-5, -5, -5, 5), (-5, 5, 1, 5), (-5, -5, 1, -5)])
FRONT = (3, 4)  # transducers at x = 0.166 m, +-10 degrees


def ranges(start=(0.0, 0.0, 0.0), data=BOX, seed=0, **sonar):
    s = Simulator(data, SimConfig(start=start, seed=seed, sonar=SonarParams(**sonar)))
    return np.array(s.sonar("r0").ranges)


def test_wall_one_metre_ahead_reads_one_metre_minus_transducer_offset():
    r = ranges()
    offset = SONAR_RING[3][0]
    for i in FRONT:  # the cone's ray nearest the normal is 2.5 degrees off it
        assert r[i] == pytest.approx(1.0 - offset, abs=0.04)


def test_ray_model_reads_along_the_axis_with_half_millimetre_noise():
    r = ranges(mode="ray")
    x, y, h = SONAR_RING[3]
    assert r[3] == pytest.approx((1.0 - x) / math.cos(h), abs=0.0006)


def test_nothing_within_max_range_reads_max_range():
    far = MapData("far", lines=[(7.0, -1.0, 7.0, 1.0)])  # 7 m ahead, beyond 5 m
    assert np.all(ranges(data=far) == 5.0)
    short = ranges(max_range=0.5)  # the wall 0.83 m ahead is beyond a 0.5 m range
    assert all(short[i] == 0.5 for i in FRONT)


def test_shallow_walls_drop_out_but_not_in_the_ray_model():
    # In a 1.4 m wide corridor the front transducers meet the side walls at ~80 degrees.
    corridor = MapData("c", lines=[(-10, 0.7, 10, 0.7), (-10, -0.7, 10, -0.7)])
    cone = ranges(data=corridor)
    ray = ranges(data=corridor, mode="ray")
    assert all(cone[i] == 5.0 for i in FRONT)
    assert all(ray[i] < 5.0 for i in FRONT)
    assert cone[0] == pytest.approx(0.7 - 0.136, abs=0.04)  # the side sonar looks straight on


def test_other_robots_are_seen():
    s = Simulator(BOX, SimConfig(start=(-3.0, 0.0, 0.0), robots=2))
    s.teleport("r1", -1.5, 0.0, 0.0)
    r = np.array(s.sonar("r0").ranges)
    gap = 1.5 - 0.340 - SONAR_RING[3][0]  # r1's body edge from r0's front transducer
    assert r[3] == pytest.approx(gap, abs=0.05)


def test_seed_repeats_and_noise_varies():
    a, b, c = ranges(seed=3), ranges(seed=3), ranges(seed=4)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)
    assert np.all((a >= 0) & (a <= 5.0))


def test_cast_helpers_on_simple_geometry():
    o = np.array([[0.0, 0.0]])
    d = np.array([[1.0, 0.0]])
    t, c = cast_segments(o, d, np.array([[2.0, -1.0, 2.0, 1.0]]))
    assert t[0] == pytest.approx(2.0) and c[0] == pytest.approx(1.0)
    t, c, k = cast_circles(
        o, d, np.array([0]), np.array([0]), np.array([[3.0, 0.0]]), np.array([0.5])
    )
    assert t[0] == pytest.approx(2.5) and c[0] == pytest.approx(1.0) and k[0] == 0
    t, _, _ = cast_circles(
        o, d, np.array([0]), np.array([0]), np.array([[0.2, 0.0]]), np.array([0.5])
    )  # a ray starting inside a circle ignores it
    assert t[0] == math.inf


def test_cone_pairs_keep_every_pair_a_ray_can_hit():
    rng = np.random.default_rng(0)
    m = SonarModel(SONAR_RING, SonarParams())
    poses = np.column_stack([rng.uniform(0, 6, 30), rng.uniform(0, 6, 30), rng.uniform(-3, 3, 30)])
    radii = np.full(30, 0.3)
    o, d = m.rays(poses)
    g, c = cone_pairs(
        o[::5],
        m.axes(poses),
        m._half,
        np.repeat(np.arange(30), 16),
        poses[:, :2],
        radii,
        np.arange(30),
        5.0,
    )
    assert len(g) < 30 * 30 * 16 / 3  # the cull does cut most pairs
    # brute force: every (ray, circle) pair that intersects must be among the candidates
    everything = np.arange(len(o) * 30)
    ray, circle = everything // 30, everything % 30
    keep = circle != ray // (16 * 5)
    t, _, k = cast_circles(o, d, ray[keep], circle[keep], poses[:, :2], radii)
    hit = np.nonzero(t <= 5.0)[0]
    candidates = set(zip(g.tolist(), c.tolist(), strict=True))
    assert hit.size and all((r // 5, k[r]) in candidates for r in hit)


def test_model_lays_out_rays_across_the_cone():
    m = SonarModel(SONAR_RING, SonarParams(rays=5))
    o, d = m.rays(np.array([[0.0, 0.0, 0.0]]))
    assert o.shape == (16 * 5, 2)
    angles = np.degrees(np.arctan2(d[15:20, 1], d[15:20, 0]))  # transducer 3: 10 deg +- 15
    assert angles == pytest.approx([-5.0, 2.5, 10.0, 17.5, 25.0])


def plain_cast(o, d, seg):
    """The ray-segment formulas written plainly (no precomputed constants, no in-place maths)."""
    px, py = seg[:, 0], seg[:, 1]
    ex, ey = seg[:, 2] - px, seg[:, 3] - py
    ox, oy, dx, dy = o[:, 0:1], o[:, 1:2], d[:, 0:1], d[:, 1:2]
    denom = dx * ey - dy * ex
    wx, wy = px - ox, py - oy
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (wx * ey - wy * ex) / denom
        u = (wx * dy - wy * dx) / denom
    t = np.where((np.abs(denom) > 1e-12) & (t > 0.0) & (u >= 0.0) & (u <= 1.0), t, np.inf)
    k = np.argmin(t, axis=1)
    rows = np.arange(len(k))
    return t[rows, k], np.abs(denom[rows, k]) / np.hypot(ex, ey)[k]


def test_cast_segments_is_the_plain_formula_bit_for_bit():
    """The fast cast (segment constants from World, in-place maths) changes no result."""
    rng = np.random.default_rng(5)
    seg = rng.uniform(-5.0, 5.0, (40, 4))
    seg[:5, 2] = seg[:5, 0]  # some vertical walls
    seg[5:10, 3] = seg[5:10, 1]  # some horizontal ones
    o = rng.uniform(-5.0, 5.0, (300, 2))
    a = rng.uniform(-math.pi, math.pi, 300)
    d = np.stack([np.cos(a), np.sin(a)], axis=1)
    d[:4] = [[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]]  # parallel to some walls
    want_t, want_c = plain_cast(o, d, seg)
    got_t, got_c = cast_segments(o, d, Segments(seg))
    assert np.isfinite(want_t).sum() > 100  # most rays hit something
    assert np.array_equal(got_t, want_t) and np.array_equal(got_c, want_c)
