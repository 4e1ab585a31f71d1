"""Map metrics on hand-made cases."""

import math

import numpy as np
import pytest

from brooks.mapmetrics import map_metrics, point_segment_distance

WALL = [0.0, 0.0, 10.0, 0.0]


def test_point_errors():
    xy = [1.0, 0.1, 5.0, -0.3, 12.0, 0.0, 3.0, 0.0]  # 0.1, 0.3, 2.0 (past the end), 0
    d = point_segment_distance(xy, [WALL])
    assert d == pytest.approx([0.1, 0.3, 2.0, 0.0])
    m = map_metrics(xy, [], [WALL])
    assert m["map_points"] == 4
    assert m["map_point_err_median_m"] == pytest.approx(0.2)
    assert m["map_line_coverage"] == 0.0 and m["map_line_false_frac"] == 0.0


def test_half_covered_and_a_false_line():
    lines = [
        0.0,
        0.05,
        5.0,
        0.05,  # covers half the wall
        0.0,
        3.0,
        2.0,
        3.0,
    ]  # matches nothing
    m = map_metrics([], lines, [WALL])
    assert m["map_line_coverage"] == pytest.approx(0.5, abs=0.01)
    assert m["map_line_false_frac"] == pytest.approx(2.0 / 7.0, abs=0.01)


def test_angle_and_distance_limits():
    tilt = math.radians(8)  # close enough, but not parallel within 5 degrees
    lines = [0.0, 0.0, 10 * math.cos(tilt), 10 * math.sin(tilt)]
    assert map_metrics([], lines, [WALL])["map_line_coverage"] < 0.1
    far = [0.0, 0.15, 10.0, 0.15]  # parallel but 0.15 m away
    m = map_metrics([], far, [WALL])
    assert m["map_line_coverage"] == 0.0 and m["map_line_false_frac"] == pytest.approx(1.0)


def test_perfect_map_and_shapes():
    walls = np.array([WALL, [10.0, 0.0, 10.0, 5.0]])
    m = map_metrics(np.array([[2.0, 0.0], [10.0, 1.0]]), walls.copy(), walls)
    assert m["map_line_coverage"] == pytest.approx(1.0)
    assert m["map_line_false_frac"] == pytest.approx(0.0)
    assert m["map_point_err_p95_m"] == pytest.approx(0.0)
    assert m["map_lines"] == 2
