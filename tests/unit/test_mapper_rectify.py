"""rectify.py: lines turned to the map's own main directions; chords that follow none dropped."""

import math

import numpy as np
import pytest
from brooks.services.mapper.ransac import Line
from brooks.services.mapper.rectify import directions, rectify


def seg(x1, y1, x2, y2, n=50):
    """A Line fitted to n points evenly along the segment, m."""
    return Line.from_points(np.column_stack((np.linspace(x1, x2, n), np.linspace(y1, y2, n))))


def room(turn=0.0):
    """A 6 x 4 m room's four walls, turned by ``turn`` rad about the origin."""
    c, s = math.cos(turn), math.sin(turn)
    walls = [(0, 0, 6, 0), (6, 0, 6, 4), (6, 4, 0, 4), (0, 4, 0, 0)]
    return [seg(c * a - s * b, s * a + c * b, c * x - s * y, s * x + c * y) for a, b, x, y in walls]


@pytest.mark.parametrize("turn", [0.0, 0.3])
def test_directions_follow_the_lines_in_any_frame(turn):
    lines = room(turn)
    ang = [math.atan2(ln.dy, ln.dx) for ln in lines]
    got = sorted(directions(np.array(ang), np.array([ln.length for ln in lines])))
    want = sorted([turn % math.pi, (turn + math.pi / 2) % math.pi])
    assert got == pytest.approx(want, abs=1e-6)


def test_a_tilted_wall_is_turned_to_its_direction_and_a_corner_chord_dropped():
    tilt = math.radians(5.0)
    tilted = seg(1.0, 1.0, 1.0 + 2 * math.cos(tilt), 1.0 + 2 * math.sin(tilt))
    chord = seg(5.2, 0.1, 5.9, 0.8)  # 45 degrees across the room's corner, 1 m
    out = rectify([*room(), tilted, chord])
    assert len(out) == 5  # the room and the tilted wall; the chord went
    row = out[-1]
    turned = math.atan2(row[3] - row[1], row[2] - row[0])
    assert abs(turned) < math.radians(1.0)  # from 5 degrees to the room's direction
    assert (row[1] + row[3]) / 2 == pytest.approx(tilted.cy, abs=1e-6)  # about its centroid


def test_two_parallel_diagonal_walls_are_a_direction_of_their_own():
    a, b = seg(1.0, 1.0, 2.1, 2.1), seg(3.0, 0.2, 4.1, 1.3)  # 1.56 m each, 1.34 m apart
    out = rectify([*room(), a, b])
    assert len(out) == 6
    assert np.allclose(out[4:], [a.endpoints(), b.endpoints()], atol=1e-6)


def test_a_long_wall_of_its_own_direction_is_kept():
    long = seg(0.5, 0.5, 3.0, 3.0)  # 3.5 m at 45 degrees, alone
    assert len(rectify([*room(), long])) == 5


def test_too_few_lines_to_know_the_directions_are_left_as_they_are():
    few = [seg(0, 0, 1, 0), seg(0, 0, 0.7, 0.7)]
    assert np.allclose(rectify(few), [ln.endpoints() for ln in few])
    assert rectify([]).shape == (0, 4)
