"""An example user behaviour: drive an outward spiral (a classic coverage pattern).

Installed with ``pip install -e examples/brooks-spiral``, it registers ``spiral`` in the
``brooks.behaviours`` entry-point group, so ``brooks behaviour spiral`` runs it.
"""

from __future__ import annotations

from brooks.behaviour import Behaviour, Observation, Wish


class Spiral(Behaviour):
    """Forward at ``speed`` m/s on a circle whose radius grows by ``growth`` m per second.

    Uses the rot_vel channel (rad/s) = speed / radius. States SPIRAL, and DONE once the radius
    passes ``max_radius`` (then it has no opinion).
    """

    name = "spiral"
    priority = 55

    def __init__(
        self,
        speed: float = 0.2,  # m/s
        start_radius: float = 0.3,  # m
        growth: float = 0.02,  # m of radius per s
        max_radius: float = 5.0,  # m
        **base,
    ):
        super().__init__(**base)
        self.speed = float(speed)
        self.start_radius = float(start_radius)
        self.growth = float(growth)
        self.max_radius = float(max_radius)
        self.t0: float | None = None

    def initialise(self) -> None:
        """A new run: the spiral starts again from ``start_radius``."""
        super().initialise()
        self.t0 = None
        self.state = "SPIRAL"

    def update(self, obs: Observation) -> Wish | None:
        """``speed`` m/s at ``speed / radius`` rad/s; None once the radius passes the maximum."""
        if self.t0 is None:
            self.t0 = obs.t
        radius = self.start_radius + self.growth * (obs.t - self.t0)
        if radius > self.max_radius:
            self.state = "DONE"
            return None
        self.state = "SPIRAL"
        return Wish(vel=self.speed, rot_vel=self.speed / radius)
