"""brooks.edges on a hand-made Observation: which readings are edges, the nearest, the error."""

from __future__ import annotations

import math

import numpy as np
import pytest

from brooks import edges
from brooks.behaviour import Observation

FAR = 5.0
# four transducers at the robot centre: ahead, left side (+90 deg), back-left (+130 deg),
# right side (-90 deg); with a zero offset an echo's bearing is the transducer's heading
HEADINGS = np.radians([0.0, 90.0, 130.0, -90.0])


def obs(ranges) -> Observation:
    """An Observation of the four centre transducers with these ranges, m."""
    n = len(HEADINGS)
    return Observation(
        tick=0,
        t=0.0,
        ranges=np.asarray(ranges, dtype=float),
        sonar_x=np.zeros(n),
        sonar_y=np.zeros(n),
        sonar_heading=HEADINGS.copy(),
        max_range=FAR,
    )


def test_the_one_set_point_and_span():
    assert 0.0 < edges.SET_POINT < edges.DETECT
    assert edges.SPAN == pytest.approx(math.radians(110.0))


def test_edge_mask_takes_bearings_within_the_span():
    o = obs([1.0, 1.0, 1.0, 1.0])
    assert list(edges.edge_mask(o)) == [True, True, False, True]
    assert list(edges.edge_mask(o, span=math.radians(45))) == [True, False, False, False]


def test_edge_mask_without_the_side_transducers():
    o = obs([1.0, 1.0, 1.0, 1.0])
    assert list(edges.edge_mask(o, use_side=False)) == [True, False, False, False]


def test_nearest_edge_is_measured_from_the_body_and_bounded_by_detect():
    radius = 0.2
    o = obs([FAR, 0.9, 0.3, 0.6])  # back-left is nearest but outside the span
    assert edges.nearest_edge(o, radius) == pytest.approx(0.4)  # right side: 0.6 - 0.2
    assert edges.nearest_edge(o, radius, detect=0.3) == math.inf
    assert edges.nearest_edge(obs([FAR] * 4), radius) == math.inf  # no echo at all


def test_follow_error_sign():
    assert edges.follow_error(edges.SET_POINT + 0.2) == pytest.approx(0.2)  # too far: +
    assert edges.follow_error(edges.SET_POINT - 0.1) == pytest.approx(-0.1)  # too close: -
    assert edges.follow_error(0.9, set_point=0.6) == pytest.approx(0.3)
