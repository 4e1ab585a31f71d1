"""A synthetic learned map of the arena for dashboard tests: sonar-like points and learned lines.

``synthetic_map(n)`` puts 80 % of ``n`` points along the true walls (Gaussian spread 3 cm),
the rest scattered up to 1.5 m off them into the floor (the misplaced echoes of a real run), and
returns the true walls plus learned lines: each wall a little off, and 24 false diagonals across
the open floor (issue 15's "dark diagonal wall lines"). ``MapServer`` serves them on the bus the
way the simulator and the mapper do (``world``, ``r0/info``, ``r0/map/snapshot``), and puts a
clock, the robot's truth (standing at (1, 1) m) and an arbiter status every 0.2 s so the panel
shows the map's size.
"""

from __future__ import annotations

import threading

import numpy as np
import zenoh

from brooks import bus
from brooks.keys import Keys
from brooks.mapfile import load_map
from brooks.messages import (
    ArbiterStatus,
    Clock,
    Command,
    MapPoints,
    MapSnapshot,
    Truth,
    WorldInfo,
)
from brooks.robots import PEOPLEBOT


def synthetic_map(n: int, seed: int = 1) -> tuple[list[float], list[float], list[float]]:
    """(true walls, learned points, learned lines) for the arena, flat m, ``n`` points."""
    walls = np.asarray(load_map("arena").lines, dtype=np.float64)
    rng = np.random.default_rng(seed)
    length = np.hypot(walls[:, 2] - walls[:, 0], walls[:, 3] - walls[:, 1])
    pick = rng.choice(len(walls), size=n, p=length / length.sum())
    f = rng.random(n)[:, None]
    xy = walls[pick, :2] + f * (walls[pick, 2:] - walls[pick, :2])
    xy += rng.normal(0.0, 0.03, (n, 2))
    off = rng.random(n) < 0.2  # misplaced echoes: towards the floor's middle
    toward = np.array([4.0, 3.0]) - xy[off]
    toward /= np.linalg.norm(toward, axis=1, keepdims=True)
    xy[off] += toward * rng.uniform(0.1, 1.5, (int(off.sum()), 1))
    lines = walls + rng.normal(0.0, 0.05, walls.shape)
    diag = np.concatenate([rng.uniform([0.5, 0.5], [7.5, 5.5], (24, 2))] * 2, axis=1)
    diag[:, 2:] += rng.uniform(-2.0, 2.0, (24, 2))
    diag[:, 2:] = np.clip(diag[:, 2:], 0.2, [7.8, 5.8])
    return (
        walls.reshape(-1).tolist(),
        xy.reshape(-1).tolist(),
        np.concatenate([lines, diag]).reshape(-1).tolist(),
    )


class MapServer:
    """Serves the arena's WorldInfo, robot r0's RobotInfo and a MapSnapshot of a synthetic map of
    ``n`` points; ``replace(n)`` swaps in another and makes the viewer fetch it, as a mapper's
    late joiner does after a missed batch."""

    def __init__(self, session: zenoh.Session, keys: Keys, n: int, seed: int = 1):
        self.session, self.keys, self.seed = session, keys, seed
        self.seq = 0
        self.walls, self.xy, self.lines = synthetic_map(n, seed)
        self.snap = MapSnapshot(robot="r0", tick=1, seq=0, xy=self.xy, lines=self.lines)
        world = WorldInfo(
            name="arena", walls=self.walls, points=[], robots=["r0"], dt=0.1, mode="realtime"
        )
        info = PEOPLEBOT.info("r0", (1.0, 1.0, 0.0))
        self.queryables = [
            bus.serve(session, keys.world(), lambda _r: world),
            bus.serve(session, keys.robot_info("r0"), lambda _r: info),
            bus.serve(session, keys.map_snapshot("r0"), lambda _r: self.snap),
        ]
        self.pubs = {
            k: bus.publisher(session, k)
            for k in (
                keys.clock(),
                keys.truth("r0"),
                keys.arbiter_status("r0"),
                keys.map_points("r0"),
            )
        }
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        tick = 0
        while not self.stop.wait(0.2):
            tick += 1
            t = tick * 0.1
            bus.put(
                self.pubs[self.keys.clock()],
                Clock(tick=tick, t=t, mode="realtime", speed=1.0, paused=False),
            )
            truth = Truth(
                robot="r0",
                tick=tick,
                t=t,
                x=1.0,
                y=1.0,
                theta=0.0,
                v=0.0,
                w=0.0,
                clearance=0.5,
                collided=False,
            )
            bus.put(self.pubs[self.keys.truth("r0")], truth)  # opens the run for the status
            cmd = Command(robot="r0", tick=tick, t=t, v=0.0, rot_vel=0.0, source="arbiter")
            status = ArbiterStatus(robot="r0", tick=tick, t=t, winner="", behaviours=[], cmd=cmd)
            bus.put(self.pubs[self.keys.arbiter_status("r0")], status)

    def replace(self, n: int) -> None:
        """Serve a map of ``n`` points and publish a batch past a gap: the viewer asks again."""
        self.seq += 10
        self.walls, self.xy, self.lines = synthetic_map(n, self.seed)
        self.snap = MapSnapshot(robot="r0", tick=1, seq=self.seq, xy=self.xy, lines=self.lines)
        batch = MapPoints(robot="r0", tick=1, t=0.1, seq=self.seq + 1, xy=[])
        bus.put(self.pubs[self.keys.map_points("r0")], batch)

    def close(self) -> None:
        """Stop putting and undeclare the queryables."""
        self.stop.set()
        self.thread.join(2.0)
        for q in self.queryables:
            q.undeclare()
