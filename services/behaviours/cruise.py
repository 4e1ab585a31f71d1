"""cruise: drive straight on at a constant velocity (ARIA's ConstantVelocity action).

Not one of the report's behaviours: the report's avoid and follow experiments drive the robot at an
obstacle or along an edge, and something has to push it forward when neither has an opinion.
Lowest priority (10), so every other behaviour subsumes it.
"""

from __future__ import annotations

from brooks.behaviour import Behaviour, Observation, Wish


class Cruise(Behaviour):
    """Always wants ``vel`` m/s (default 0.2) and no heading change; state CRUISE."""

    name = "cruise"
    priority = 10

    def __init__(self, *, vel: float = 0.2, **kwargs):
        super().__init__(**kwargs)
        self.vel = float(vel)

    def update(self, obs: Observation) -> Wish | None:
        """Always ``vel`` m/s straight on."""
        self.state = "CRUISE"
        return Wish(vel=self.vel, heading=0.0)
