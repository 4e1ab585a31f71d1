"""Edge following's one definition of "the edge" and of the follow error, in m.

The follow behaviour steers on it, the dashboard plots it and the run metrics score it, so all
three read these constants and functions (the report's 500 mm set point and 1000 mm detection
range, ARIA's ``currentReadingPolar(-110, 110)`` span). An edge reading is an echo whose bearing
from the robot centre is within +-``SPAN``; its distance is from the robot *body* (a circle of
the robot's radius), since sonar ranges start at the transducer face.
"""

from __future__ import annotations

import math

import numpy as np

SET_POINT = 0.5
"""m from the body: the distance edge following holds (the report's 500 mm)."""
DETECT = 1.0
"""m from the body: edges farther than this are not followed (the report's 1000 mm)."""
SPAN = math.radians(110.0)
"""rad: readings whose echo bearing is within +-SPAN may be edges."""


def edge_mask(obs, span: float = SPAN, use_side: bool = True) -> np.ndarray:
    """Which of ``obs``'s readings may be edges: echo bearing within +-``span`` rad;
    ``use_side=False`` drops the +-90 deg side transducers."""
    ex, ey = obs.echo_points()
    mask = np.abs(np.arctan2(ey, ex)) <= span + 1e-9
    if not use_side:
        mask &= np.abs(np.abs(obs.sonar_heading) - math.pi / 2) > math.radians(1.0)
    return mask


def nearest_edge(obs, radius: float, detect: float = DETECT, span: float = SPAN) -> float:
    """The nearest edge reading's distance from the body, m; ``inf`` when none is within
    ``detect``."""
    clear = obs.clearances(radius)
    near = clear[edge_mask(obs, span) & (clear <= detect)]
    return float(near.min()) if near.size else math.inf


def follow_error(distance: float, set_point: float = SET_POINT) -> float:
    """How far the robot is off the set point, m: + too far from the edge, - too close."""
    return distance - set_point
