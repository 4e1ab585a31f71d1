"""A stand-in stack for dashboard tests and benchmarks: one process playing sim, arbiter and mapper.

It serves ``world``, ``<robot>/info``, ``<robot>/map/snapshot`` and ``sim/control``, and each tick
publishes clock, truth, sonar, map pose, arbiter status and a batch of map points sampled along
the walls. The robot drives a circle; nothing here is physics. Used where the real services do
not exist yet, and by bench/bench_viewer.py to grow a map of any size quickly.
"""

from __future__ import annotations

import math
import random
import threading

import zenoh

from brooks import bus
from brooks.keys import Keys
from brooks.mapfile import load_map
from brooks.messages import (
    ArbiterStatus,
    BehaviourStatus,
    Clock,
    Command,
    MapPoints,
    MapSnapshot,
    Pose,
    Reply,
    SimControl,
    Sonar,
    Truth,
    WorldInfo,
)
from brooks.robots import PEOPLEBOT

BEHAVIOURS = (("avoid", 70), ("follow", 60), ("wander", 50))


class FakeStack:
    """Publishes a fake robot ``r0`` on ``session`` from a thread; ``dead`` names are shown dead."""

    def __init__(
        self,
        session: zenoh.Session,
        keys: Keys,
        world: str = "arena",
        rate: float = 20.0,
        points_per_tick: int = 20,
        seed: int = 1,
    ):
        self.session, self.keys, self.rate = session, keys, rate
        self.map = load_map(world)
        self.walls = [c for ln in self.map.lines for c in ln]
        self.points_per_tick = points_per_tick
        self.rng = random.Random(seed)
        self.robot = "r0"
        self.tick = 0
        self.paused = False
        self.dead: set[str] = set()
        self.xy: list[float] = []
        self.seq = -1
        self.lock = threading.Lock()
        (x0, y0), (x1, y1) = self.map.bounds()
        self.centre = ((x0 + x1) / 2, (y0 + y1) / 2)
        self.radius = max(0.5, min(x1 - x0, y1 - y0) / 4)
        m = PEOPLEBOT
        self.info = m.info("r0", (self.centre[0], self.centre[1], 0.0))
        self.queryables = [
            bus.serve(
                session,
                keys.world(),
                lambda _r: WorldInfo(
                    name=self.map.name,
                    walls=self.walls,
                    points=[],
                    robots=["r0"],
                    dt=0.1,
                    mode="realtime",
                ),
            ),
            bus.serve(session, keys.robot_info("r0"), lambda _r: self.info),
            bus.serve(session, keys.map_snapshot("r0"), lambda _r: self.snapshot()),
            bus.serve(session, keys.sim_control(), self.control, SimControl),
        ]
        self.pubs = {
            k: bus.publisher(session, k)
            for k in (
                keys.clock(),
                keys.truth("r0"),
                keys.sonar("r0"),
                keys.map_pose("r0"),
                keys.arbiter_status("r0"),
                keys.map_points("r0"),
            )
        }

    def snapshot(self) -> MapSnapshot:
        with self.lock:
            return MapSnapshot(robot="r0", tick=self.tick, seq=self.seq, xy=list(self.xy), lines=[])

    def control(self, req: SimControl) -> Reply:
        if req.op in ("pause", "resume"):
            self.paused = req.op == "pause"
        elif req.op == "reset":
            with self.lock:
                self.tick, self.xy, self.seq = 0, [], -1
        elif req.op != "status":
            return Reply(ok=False, message=f"unknown op {req.op}")
        return Reply(ok=True, message=f"tick {self.tick}")

    def wall_points(self, n: int) -> list[float]:
        """``n`` points on random walls with a little noise, flat m."""
        out = []
        lines = self.map.lines
        for _ in range(n):
            x1, y1, x2, y2 = lines[self.rng.randrange(len(lines))]
            f = self.rng.random()
            out += [
                x1 + f * (x2 - x1) + self.rng.gauss(0, 0.02),
                y1 + f * (y2 - y1) + self.rng.gauss(0, 0.02),
            ]
        return out

    def step(self) -> None:
        """Publish one tick."""
        k = self.keys
        t = self.tick * 0.1
        a = t * 0.2
        x = self.centre[0] + self.radius * math.cos(a)
        y = self.centre[1] + self.radius * math.sin(a)
        th = math.atan2(math.sin(a + math.pi / 2), math.cos(a + math.pi / 2))
        ranges = [min(5.0, 0.4 + 0.3 * i + 0.2 * math.sin(t)) for i in range(16)]
        bus.put(
            self.pubs[k.truth("r0")],
            Truth(
                robot="r0",
                tick=self.tick,
                t=t,
                x=x,
                y=y,
                theta=th,
                v=0.2,
                w=0.2,
                clearance=0.3 + 0.1 * math.sin(t),
                collided=False,
            ),
        )
        bus.put(
            self.pubs[k.sonar("r0")],
            Sonar(robot="r0", tick=self.tick, t=t, ranges=ranges, max_range=5.0),
        )
        bus.put(
            self.pubs[k.map_pose("r0")],
            Pose(robot="r0", tick=self.tick, t=t, x=x + 0.3, y=y, theta=th),
        )
        rows = [
            BehaviourStatus(
                name=n,
                priority=p,
                state="idle" if n in self.dead else "go",
                alive=n not in self.dead,
                answered=n not in self.dead,
                active=n not in self.dead,
                suppressed=False,
            )
            for n, p in BEHAVIOURS
        ]
        winner = next((r.name for r in rows if r.alive), "")
        bus.put(
            self.pubs[k.arbiter_status("r0")],
            ArbiterStatus(
                robot="r0",
                tick=self.tick,
                t=t,
                winner=winner,
                behaviours=rows,
                cmd=Command(robot="r0", tick=self.tick, t=t, v=0.2, rot_vel=0.2, source="arbiter"),
            ),
        )
        if self.points_per_tick:
            xy = self.wall_points(self.points_per_tick)
            with self.lock:
                self.seq += 1
                self.xy += xy
                seq = self.seq
            bus.put(
                self.pubs[k.map_points("r0")],
                MapPoints(robot="r0", tick=self.tick, t=t, seq=seq, xy=xy),
            )
        bus.put(
            self.pubs[k.clock()],
            Clock(tick=self.tick, t=t, mode="realtime", speed=1.0, paused=self.paused),
        )
        self.tick += 1

    def run(self, stop: threading.Event) -> None:
        period = 1.0 / self.rate
        while not stop.wait(period):
            if not self.paused:
                self.step()

    def close(self) -> None:
        for q in self.queryables:
            q.undeclare()
        for p in self.pubs.values():
            p.undeclare()
