"""Obstacle avoidance (the report's section 3.1): binary control, turn hard away from what is ahead.

"Ahead" means: an echo from a front transducer (heading within +-``ahead_deg``, default 50 deg,
so transducers 1-6 of the PeopleBot ring) whose echo point lies within ``proximity`` (0.25 m)
of the robot's *body*, not of the transducer face. The ring sits well inside the 0.34 m body
circle, so a raw range of 0.25 m from the front transducers would already be only ~0.08 m from
the body: measuring from the body is what makes the report's 0.10 m goal reachable.

While something is ahead the behaviour asks for a heading change of +-135 deg at 0.025 m/s
(strength 1.0): left when the nearest echo is on the right, right when it is on the left, left
when head-on (both sides within ``head_on_tolerance``). Once turning it keeps its direction
until the way ahead is clear, so it does not dither in corners (the report's Figure 12c).

Two additions to the report, found by tuning in ``brooks.launch.inprocess``: the +-90 deg side
transducers also trigger, at ``side_proximity`` (0.12 m), since a convex corner can slip between
the front rays; and closer than ``stop_distance`` (0.18 m) the turn is made on the spot, since
the robot's rotation cannot reverse at once and 0.025 m/s forward pushed it into corners.

Report (``Desire.report``, docs/protocol.md): ``nearest_m``, the least distance from the body
of an echo among the readings it watches (the "ahead" and the +-90 deg side transducers), m, on
every tick one of them has an echo, turning or not; none when none has.
"""

from __future__ import annotations

import math

import numpy as np

from brooks.behaviour import Behaviour, Observation, Wish


class Avoid(Behaviour):
    """States IDLE / TURN_LEFT / TURN_RIGHT; priority 70; required (the robot stops without it)."""

    name = "avoid"
    priority = 70
    required = True

    def __init__(
        self,
        proximity: float = 0.25,  # m from the body: start turning
        turn_heading_deg: float = 135.0,  # deg, heading change asked for while turning
        turn_speed: float = 0.025,  # m/s, forward speed while turning
        ahead_deg: float = 50.0,  # deg, transducers within +- this count as "ahead"
        head_on_tolerance: float = 0.02,  # m, left and right this close count as head-on
        side_proximity: float = 0.12,  # m from the body, for the +-90 deg side transducers
        stop_distance: float = 0.18,  # m from the body: closer than this, turn on the spot
        **base,
    ):
        super().__init__(**base)
        self.proximity = float(proximity)
        self.turn_heading = math.radians(float(turn_heading_deg))
        self.turn_speed = float(turn_speed)
        self.ahead = math.radians(float(ahead_deg))
        self.head_on_tolerance = float(head_on_tolerance)
        self.side_proximity = float(side_proximity)
        self.stop_distance = float(stop_distance)

    def update(self, obs: Observation) -> Wish | None:
        """Turn hard away while something is near ahead (or at the side); None when clear."""
        clear = obs.clearances(self.radius)
        h = np.abs(obs.sonar_heading)
        ahead = h <= self.ahead + 1e-9
        side = np.abs(h - math.pi / 2) < math.radians(1.0)
        near = (ahead & (clear < self.proximity)) | (side & (clear < self.side_proximity))
        watched = clear[ahead | side]
        nearest = float(watched.min()) if watched.size else math.inf
        self.report = {"nearest_m": nearest} if math.isfinite(nearest) else {}
        if not near.any():
            self.state = "IDLE"
            return None
        if self.state == "IDLE":
            look = ahead | side
            left = clear[look & (obs.sonar_y > 0)]
            right = clear[look & (obs.sonar_y < 0)]
            min_left = left.min() if left.size else math.inf
            min_right = right.min() if right.size else math.inf
            if min_left < min_right - self.head_on_tolerance:
                self.state = "TURN_RIGHT"  # obstacle on the left
            else:
                self.state = "TURN_LEFT"  # obstacle on the right, or head-on
        sign = 1.0 if self.state == "TURN_LEFT" else -1.0
        speed = self.turn_speed if clear[near].min() >= self.stop_distance else 0.0
        return Wish(vel=speed, heading=sign * self.turn_heading)
