"""Edge following (the report's section 3.2): a PID on the distance to the nearest edge.

The edge distance is the nearest echo's distance from the robot *body* (circle of the robot's
radius), among the edge readings (``brooks.edges``, the one definition of "the edge" and of the
follow error). It is followed when within ``detect`` (default ``edges.DETECT``, the report's
1000 mm) at a set point of ``setpoint`` (default ``edges.SET_POINT``, the report's 500 mm). The
PID keeps the report's units so its gains mean what they meant: error in mm, output a heading
change in degrees, converted to rad at the end:

    e = follow_error(distance, setpoint) in mm;  P = Kp e;  I = Ki * sum(last 50 e)
    D = Kd (e - e_last);  out_deg = P + I + D
    edge on the left: heading = +out;  edge on the right: heading = -out

So too far from a left edge (e > 0) turns left, towards it; closing in on it (e falling) turns
right. The output is clamped to +-``max_turn_deg`` (90 deg) per tick.

Edge readings: echoes whose bearing from the robot centre is within +-``span_deg`` (default
``edges.SPAN``, 110 deg), as ARIA's ``currentReadingPolar(-110, 110)`` picks them: the front
transducers and both pairs of +-90 deg side ones (the rear pair sits 0.157 m back, so corners
are taken late and wide, as the report says). ``use_side=False`` drops the +-90 deg
transducers; without them the octagon is lost from the outside. ``smooth`` averages the
distance over that many ticks (1: raw, the report's) for noisy sonar. The followed side sticks
while it still has an edge in range; the PID memory is cleared when following starts or the
side changes. See docs/behaviours.md for figures.

Report (``Desire.report``, docs/protocol.md): ``error_m``, the error the PID steers on
(``edges.follow_error`` of the smoothed distance and ``setpoint``, m: + too far, - too close),
on every FOLLOW tick; none while IDLE (no edge within ``detect``).

``TUNED`` is the tuned variant: the report's gains with the distance averaged over 5 ticks
(``[params.follow] smooth = 5`` in a scenario). On the cone sonar it weaves a third as much.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from brooks import edges
from brooks.behaviour import Behaviour, Observation, Wish

TUNED = {"smooth": 5}
"""The tuned follow's parameters (the gains stay the report's): the cone sonar's ~0.01 m range
noise, differenced by Kd, is what weaves the path; a 5-tick average (0.5 s) takes most of it out.
In-process, seed 1, octagon outside, cone sonar: weave 0.084 -> 0.027 m, least clearance 0.245
-> 0.470 m (docs/behaviours.md, scenarios/follow_octagon_cone*.toml)."""


class Follow(Behaviour):
    """States IDLE / FOLLOW; priority 60."""

    name = "follow"
    priority = 60

    def __init__(
        self,
        setpoint: float = edges.SET_POINT,  # m from the body
        detect: float = edges.DETECT,  # m from the body: edges farther away are ignored
        kp: float = 0.03,  # deg per mm
        ki: float = 0.00005,  # deg per mm, on the sum of the last `window` errors
        kd: float = 1.3,  # deg per mm of change per tick
        window: int = 50,  # ring-buffer length for the integral
        speed: float = 0.15,  # m/s while following
        span_deg: float = math.degrees(edges.SPAN),  # deg, edge readings' bearing span
        use_side: bool = True,  # include the +-90 deg side transducers
        max_turn_deg: float = 90.0,  # deg, clamp on the heading change per tick
        smooth: int = 1,  # ticks of distance averaged before the PID (1: raw, the report's)
        **base,
    ):
        super().__init__(**base)
        self.setpoint = float(setpoint)
        self.detect = float(detect)
        self.kp, self.ki, self.kd = float(kp), float(ki), float(kd)
        self.errors: deque[float] = deque(maxlen=int(window))
        self.speed = float(speed)
        self.span = math.radians(float(span_deg))
        self.use_side = bool(use_side)
        self.max_turn = float(max_turn_deg)
        self.distances: deque[float] = deque(maxlen=max(1, int(smooth)))
        self.side = 0  # +1 edge on the left, -1 on the right, 0 none

    def initialise(self) -> None:
        """A new run: no followed side, no PID or smoothing memory."""
        super().initialise()
        self.errors.clear()
        self.distances.clear()
        self.side = 0

    def update(self, obs: Observation) -> Wish | None:
        """Steer on the nearest edge of the followed side (None when no edge is in range)."""
        clear = obs.clearances(self.radius)
        mask = edges.edge_mask(obs, self.span, self.use_side) & (clear <= self.detect)
        if not mask.any():
            self.state, self.side = "IDLE", 0
            self.errors.clear()
            self.distances.clear()
            return None
        _, ey = obs.echo_points()
        sides = np.where(ey >= 0, 1, -1)
        on_side = mask & (sides == self.side)
        if not on_side.any():  # start, or the followed edge is gone: take the nearest
            nearest = int(np.argmin(np.where(mask, clear, np.inf)))
            self.side = int(sides[nearest])
            self.errors.clear()
            self.distances.clear()
            on_side = mask & (sides == self.side)
        self.distances.append(float(clear[on_side].min()))
        distance = sum(self.distances) / len(self.distances)
        self.state = "FOLLOW"
        self.report = {"error_m": edges.follow_error(distance, self.setpoint)}
        return Wish(vel=self.speed, heading=self.side * math.radians(self.pid(distance)))

    def pid(self, distance: float) -> float:
        """The report's PID: distance m in, heading change deg out (clamped)."""
        error = edges.follow_error(distance, self.setpoint) * 1000.0  # mm
        last = self.errors[-1] if self.errors else error
        self.errors.append(error)
        out = self.kp * error + self.ki * sum(self.errors) + self.kd * (error - last)
        return max(-self.max_turn, min(self.max_turn, out))
