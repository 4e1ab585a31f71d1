"""Wandering (the report's section 3.3): straight for a random distance, then a random turn.

Drive at ``speed`` (0.05 m/s) for a random ``500 + rand() % 1000`` mm (0.5-1.5 m, measured by
odometry from where the last turn ended), then turn by ``20 + rand() % 140`` degrees (20-159);
an odd angle turns right, an even one left, as in the report. The turn is complete when the
odometry heading reaches (or passes) the heading at its start plus the angle, within
``tolerance_deg``; a turn that other behaviours keep undoing is given up after
``turn_timeout`` (15 s, an addition to the report against livelock). During a turn the
behaviour asks for the remaining heading change at zero speed. It always has an opinion, so it
is the fallback when nothing else wants to move.
The random source is ``random.Random(seed)``: one seed, one trace.
"""

from __future__ import annotations

import math
import random

from brooks.behaviour import Behaviour, Observation, Wish
from brooks.geometry import wrap


class Wander(Behaviour):
    """States FORWARD / TURN_LEFT / TURN_RIGHT; priority 50."""

    name = "wander"
    priority = 50

    def __init__(
        self,
        speed: float = 0.05,  # m/s
        min_distance: float = 0.5,  # m
        max_distance: float = 1.5,  # m (exclusive, in whole mm)
        min_angle_deg: int = 20,  # deg
        max_angle_deg: int = 160,  # deg (exclusive, in whole degrees)
        tolerance_deg: float = 2.0,  # deg: the turn counts as complete this close
        turn_timeout: float = 15.0,  # s: a turn not done by then (blocked) is given up
        seed: int | None = 0,
        **base,
    ):
        super().__init__(**base)
        self.speed = float(speed)
        self.min_mm, self.max_mm = round(min_distance * 1000), round(max_distance * 1000)
        self.min_deg, self.max_deg = int(min_angle_deg), int(max_angle_deg)
        self.tolerance = math.radians(float(tolerance_deg))
        self.turn_timeout = float(turn_timeout)
        self.turn_start = 0.0  # s, sim time the turn began
        self.seed = seed
        self.rng = random.Random(seed)
        self.distance = 0.0  # m, this leg's length
        self.origin: tuple[float, float] | None = None  # where this leg started (odometry)
        self.target = 0.0  # rad, odometry heading that ends the turn
        self.turn_sign = 0

    def initialise(self) -> None:
        """A new run: the random source restarts from ``seed`` and a first leg is drawn."""
        super().initialise()
        self.rng = random.Random(self.seed)
        self.origin = None
        self.state = "FORWARD"
        self.distance = self.draw_distance()

    def draw_distance(self) -> float:
        """m, as the report: ``rand() % 1000 + 500`` mm."""
        return (self.min_mm + self.rng.randrange(self.max_mm - self.min_mm)) / 1000.0

    def draw_angle(self) -> int:
        """deg, as the report: ``rand() % 140 + 20``."""
        return self.min_deg + self.rng.randrange(self.max_deg - self.min_deg)

    def update(self, obs: Observation) -> Wish | None:
        """Drive the leg, then turn by the drawn angle (the remaining heading change, rad)."""
        if self.state not in ("FORWARD", "TURN_LEFT", "TURN_RIGHT"):
            self.initialise()
        if self.origin is None:
            self.origin = (obs.x, obs.y)
        if self.state == "FORWARD":
            if math.hypot(obs.x - self.origin[0], obs.y - self.origin[1]) < self.distance:
                return Wish(vel=self.speed, heading=0.0)
            angle = self.draw_angle()
            self.turn_sign = -1 if angle % 2 else 1  # odd right, even left
            self.target = wrap(obs.theta + self.turn_sign * math.radians(angle))
            self.state = "TURN_RIGHT" if self.turn_sign < 0 else "TURN_LEFT"
            self.turn_start = obs.t
        remaining = wrap(self.target - obs.theta)
        timed_out = obs.t - self.turn_start > self.turn_timeout
        if remaining * self.turn_sign <= self.tolerance or timed_out:  # reached, passed, gave up
            self.state = "FORWARD"
            self.origin = (obs.x, obs.y)
            self.distance = self.draw_distance()
            return Wish(vel=self.speed, heading=0.0)
        return Wish(vel=0.0, heading=remaining)
