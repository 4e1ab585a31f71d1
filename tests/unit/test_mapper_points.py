"""Sonar echoes to world points (hand-computed) and the batcher's rules."""

import math

import numpy as np
import pytest
from brooks.services.mapper.points import PointBatcher, echo_points

from brooks.robots import PEOPLEBOT

SX = [p[0] for p in PEOPLEBOT.sonar]
SY = [p[1] for p in PEOPLEBOT.sonar]
SH = [p[2] for p in PEOPLEBOT.sonar]


def test_front_transducer_at_the_origin():
    # transducer 3: (0.166, 0.027) facing +10 deg; 1 m echo, robot at the origin facing +x
    ranges = [5.0] * 16
    ranges[3] = 1.0
    xy, idx = echo_points((0.0, 0.0, 0.0), SX, SY, SH, ranges, 5.0)
    h = math.radians(10)
    assert idx.tolist() == [3]
    assert xy[0] == pytest.approx([0.166 + math.cos(h), 0.027 + math.sin(h)])


def test_rotation_and_translation():
    # transducer 0 at (0.069, 0.136) facing +90 deg; robot at (2, 1) facing +90 deg
    ranges = [5.0] * 16
    ranges[0] = 0.5
    xy, _ = echo_points((2.0, 1.0, math.pi / 2), SX, SY, SH, ranges, 5.0)
    # robot frame point (0.069, 0.636) -> rotated (-0.636, 0.069) -> (1.364, 1.069)
    assert xy[0] == pytest.approx([1.364, 1.069])


def test_max_range_is_no_point_and_option_clips():
    ranges = [5.0] * 16
    ranges[4], ranges[5] = 2.0, 4.5
    xy, idx = echo_points((0.0, 0.0, 0.0), SX, SY, SH, ranges, 4.0)
    assert idx.tolist() == [4]


def batcher(**kw):
    return PointBatcher(SX, SY, SH, 5.0, **kw)


def test_every_other_sweep_and_batches_of_five_distinct():
    b = batcher(batch=5, every=2)
    ranges = [1.0] * 16  # 16 echoes per used sweep
    out = b.add((0, 0, 0), ranges)  # used
    assert [len(f) for f in out] == [10, 10, 10]  # three batches of 5 points, one left over
    assert b.pending == 1
    assert b.add((0, 0, 0), ranges) == []  # skipped sweep
    assert b.used == 1 and b.sweeps == 2
    out = b.add((0, 0, 0), ranges)
    assert sum(len(f) for f in out) // 2 == 15 and b.pending == 2


def test_batches_hold_distinct_transducers():
    b = batcher(batch=5, every=1)
    ranges = [5.0] * 16
    ranges[3] = 1.0  # one transducer only
    for _ in range(5):  # flush_after=5 used sweeps
        assert b.add((0, 0, 0), ranges) == []
    out = b.add((0, 0, 0), ranges)  # the oldest has now waited flush_after sweeps
    assert len(out) >= 1 and all(len(f) == 2 for f in out)  # never two points of one sensor


def test_sector_order_and_consistent_points():
    b = batcher(batch=16, every=1)
    ranges = list(np.linspace(1.0, 2.5, 16))
    (flat,) = b.add((1.0, 2.0, 0.3), ranges)
    ref, _ = echo_points((1.0, 2.0, 0.3), SX, SY, SH, ranges, 5.0)
    got = np.array(flat).reshape(-1, 2)
    # same set of points, reordered sector by sector
    assert sorted(map(tuple, got.round(9))) == sorted(map(tuple, ref.round(9)))
    with pytest.raises(ValueError):
        batcher(batch=0)
